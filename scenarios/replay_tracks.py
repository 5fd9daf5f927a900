"""Planned motions as SUMO executes them: one ``Track`` per planned vehicle, sampled at
every step, and the completion of its lane change."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from mergeproof.scenarios.network import Geometry
from mergeproof.scenarios.replay_sumo import LANE, POS
from mergeproof.strategies.arith import FLOAT
from mergeproof.strategies.plan import LANES, Plan

EPS_T = 1e-9
NEVER = 1 << 62  # a step index no run reaches


@dataclass
class Track:
    """One planned vehicle's clamped motion, evaluated fast in floats."""

    id: str
    t_dec: float  # scenario time of the decision the plan counts from
    starts: list[float]
    xs: list[float]
    vs: list[float]
    accs: list[float]
    lane: str
    to_lane: str | None
    lane_change: float | None  # scenario time
    requested: bool = False
    changed: bool = False
    last_cmd: float | None = None
    # Per-step samples from step ``k0`` on (``sample``): the replay's inner loop then
    # indexes lists instead of evaluating pieces.
    k0: int = 0
    px: list[float] = field(default_factory=list)
    pv: list[float] = field(default_factory=list)
    li_from: int = 0
    li_to: int = 0
    k_switch: int = NEVER  # first step index on ``to_lane`` (never: no lane change)

    def sample(self, k0: int, k_end: int, dt: float) -> None:
        """Planned position and commanded speed (>= 0: a negative speed would hand
        control back to SUMO) at every step time k * dt, k0 <= k <= k_end."""
        import numpy as np

        t = np.arange(k0, k_end + 1) * dt
        rel = t - self.t_dec
        i = np.maximum(np.searchsorted(np.asarray(self.starts), rel + EPS_T, side="right") - 1, 0)
        tau = rel - np.asarray(self.starts)[i]
        v0, a = np.asarray(self.vs)[i], np.asarray(self.accs)[i]
        self.k0 = k0
        self.px = (np.asarray(self.xs)[i] + v0 * tau + 0.5 * a * tau * tau).tolist()
        self.pv = np.maximum(v0 + a * tau, 0.0).tolist()
        self.li_from = LANES.index(self.lane)
        self.li_to = self.li_from if self.to_lane is None else LANES.index(self.to_lane)
        if self.lane_change is not None and self.to_lane is not None:
            self.k_switch = max(k0, math.ceil((self.lane_change - EPS_T) / dt))


def tracks(
    plan: Plan, t_dec: float, v_max: float, steps: tuple[int, int, float] | None = None
) -> dict[str, Track]:
    """Tracks of the planned vehicles; ``steps`` = (k0, k_end, dt) also samples them
    at every step in [k0, k_end] (``Track.sample``)."""
    out: dict[str, Track] = {}
    for vp in plan.vehicles:
        pieces = vp.traj.clamped(FLOAT, v_max).pieces(FLOAT)
        lc = None if vp.lane_change is None else t_dec + float(vp.lane_change)
        out[vp.id] = Track(
            id=vp.id,
            t_dec=t_dec,
            starts=[float(p.t0) for p in pieces],
            xs=[float(p.x) for p in pieces],
            vs=[float(p.v) for p in pieces],
            accs=[float(p.a) for p in pieces],
            lane=vp.lane,
            to_lane=vp.to_lane,
            lane_change=lc,
        )
        if steps is not None:
            out[vp.id].sample(*steps)
    return out


def complete_lane_change(
    veh_api: Any, geo: Geometry, lane_map: dict[str, tuple[int, float]], tr: Track, r: dict[int, Any]
) -> None:
    """Confirm a requested lane change, or carry it out with ``moveTo``.

    SUMO drops a ``changeLane`` request in the step in which the vehicle also crosses
    onto the next edge (p passing x = 0 or x = L_b while it changes lanes); moving it
    sideways to the same position on the target lane executes the plan exactly.
    ``lane_map`` maps a SUMO lane id to (logical lane index, x offset).
    """
    li, _ = lane_map[r[LANE]]
    tr.changed = True
    if tr.to_lane is None or LANES[li] == tr.to_lane:
        return
    lane_id = geo.lane_on_edge(r[LANE].rpartition("_")[0], tr.to_lane)
    if lane_id is None:
        return  # no such lane here (e.g. R still on the ramp edge): a lane failure
    try:
        veh_api.moveTo(tr.id, lane_id, r[POS])
    except Exception:  # libsumo.TraCIException: left as a lane failure ("diverged")
        return
    r[LANE] = lane_id
