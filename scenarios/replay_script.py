"""Scripted vehicles in a replay (SPEC §4 ``actions``): vehicles outside every plan
that brake, accelerate or change lanes when their script says so.

An acceleration window is followed exactly: speed mode 32 and, in every step that
overlaps the window, ``setSpeed`` of the ballistic next speed (the speed at the step's
start plus ``accel`` times the part of the step inside the window, kept in
[0, v_max]); from the first step after it the vehicle drives on its own again (default
speed mode, ``setSpeed(-1)``).  A lane action at t is a ``changeLane`` to the other
mainline lane, made (lane-change mode 0) so that the vehicle is in it at the first step
time >= t, the same rule as a planned lane change.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from mergeproof.scenarios.network import Geometry
from mergeproof.scenarios.replay_sumo import (
    LANE,
    LC_MODE_DEFAULT,
    LC_MODE_PLAN,
    POS,
    SPEED,
    SPEED_MODE_DEFAULT,
    SPEED_MODE_PLAN,
    Results,
)
from mergeproof.scenarios.replay_tracks import EPS_T
from mergeproof.scenarios.scenario import Scenario
from mergeproof.strategies.plan import LANES

MAINLINE = ("outer", "inner")


@dataclass
class _Window:
    """An acceleration window in step units: [u0, u1) with u = t / dt."""

    u0: float
    u1: float
    accel: float


@dataclass
class _LaneAction:
    vid: str
    lane: str
    k: int  # the loop step whose move brings the vehicle into ``lane``
    requested: bool = False


def _in_steps(t: float, dt: float) -> float:
    # A window edge on a step boundary counts as exactly that boundary, so a step wholly
    # inside a window changes the speed by exactly accel * dt.
    u = t / dt
    r = round(u)
    return float(r) if abs(u - r) < 1e-9 else u


class Scripts:
    """Every scripted vehicle of one run; ``before_step`` / ``after_step`` around each
    SUMO step carry their actions out.  False when the scenario scripts nobody."""

    def __init__(self, scn: Scenario, geo: Geometry, lane_map: dict[str, tuple[int, float]],
                 dt: float, v_max: float) -> None:
        self.ids = scn.scripted
        self.geo, self.lane_map, self.dt, self.v_max = geo, lane_map, dt, v_max
        self.windows: dict[str, list[_Window]] = {}
        self.lane_actions: list[_LaneAction] = []
        for veh in scn.vehicles:
            for a in veh.actions:
                if a.lane is not None:
                    k = max(1, math.ceil((a.t - EPS_T) / dt))
                    self.lane_actions.append(_LaneAction(veh.id, a.lane, k))
                else:
                    w = _Window(_in_steps(a.t, dt), _in_steps(a.end, dt), float(a.accel or 0.0))
                    self.windows.setdefault(veh.id, []).append(w)
        self.held: set[str] = set()  # vehicles in speed mode 32 now
        self.pending: list[_LaneAction] = []  # requested, not yet confirmed

    def __bool__(self) -> bool:
        return bool(self.ids)

    def before_step(self, veh_api: Any, k: int, res: Results) -> None:
        """Commands for the move from step k − 1 to step k (``res``: the state at k − 1)."""
        for vid, windows in self.windows.items():
            r = res.get(vid)
            if r is None:
                continue  # left the network
            dv, active = 0.0, False
            for w in windows:
                inside = min(float(k), w.u1) - max(float(k - 1), w.u0)
                if inside > 1e-9:
                    dv += w.accel * inside * self.dt
                    active = True
            if active:
                if vid not in self.held:
                    veh_api.setSpeedMode(vid, SPEED_MODE_PLAN)
                    self.held.add(vid)
                veh_api.setSpeed(vid, min(max(r[SPEED] + dv, 0.0), self.v_max))
            elif vid in self.held:
                veh_api.setSpeed(vid, -1)
                veh_api.setSpeedMode(vid, SPEED_MODE_DEFAULT)
                self.held.discard(vid)
        for act in self.lane_actions:
            if act.requested or k < act.k:
                continue
            act.requested = True
            r = res.get(act.vid)
            if r is None:
                continue
            now = LANES[self.lane_map[r[LANE]][0]]
            if now not in MAINLINE or now == act.lane:
                continue  # already there by its own driving, or not on the mainline: nothing to do
            # The lane of the edge the vehicle will be on after this move.
            x_next = self.geo.from_sumo(r[LANE], r[POS])[1] + r[SPEED] * self.dt
            lane_id, _ = self.geo.to_sumo(act.lane, x_next)
            veh_api.setLaneChangeMode(act.vid, LC_MODE_PLAN)
            veh_api.changeLane(act.vid, int(lane_id.rpartition("_")[2]), 0.0)
            self.pending.append(act)

    def after_step(self, veh_api: Any, res: Results) -> None:
        """Confirm the lane changes requested before this step (``moveTo`` where SUMO
        dropped the request at an edge crossing), then hand lane choice back."""
        for act in self.pending:
            r = res.get(act.vid)
            if r is None:
                continue
            if LANES[self.lane_map[r[LANE]][0]] != act.lane:
                lane_id = self.geo.lane_on_edge(r[LANE].rpartition("_")[0], act.lane)
                if lane_id is not None:
                    try:
                        veh_api.moveTo(act.vid, lane_id, r[POS])
                        r[LANE] = lane_id
                    except Exception:  # libsumo.TraCIException: the change just did not happen
                        pass
            veh_api.setLaneChangeMode(act.vid, LC_MODE_DEFAULT)
        self.pending = []
