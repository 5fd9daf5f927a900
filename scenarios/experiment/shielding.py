"""The proved runtime shield (``strategies.shield``, SPEC §7) on the experiment's SUMO states.

Pure: reads the last step's observations (``observe.LaneRows`` and the speeds), commands nothing.
The driver (``scenarios.experiment.driver``) applies its answers:

* ``command``: a vehicle under a plan (or braking under the shield) against every vehicle
  ahead of it in its lane — ``command_lane`` at the step's start with the acceleration it
  is about to hold for the step; a braking answer means: brake at b_f, plan handed back.
* ``release_ok``: a vehicle leaves the shield for SUMO's own driving only in Inv with
  everyone ahead (the hand-back condition of ``strategies.shield``).
* ``change_block``: a planned lane change is made only if the mover keeps Safe_ρ against
  every vehicle ahead in the target lane, every vehicle behind it there under a plan or the
  shield is in Inv behind it (it then monitors the mover from this step on: ``Move``), and
  its nearest unplanned new follower keeps its own Safe_ρ for any command up to its A_f
  (SUMO's driver picks that command; Safe_ρ is monotone in it).

Vehicles farther than ``strategies.shield.reach_gap`` are skipped: beyond it no pair can
fail, so the answers are those of ``command_lane`` over everyone ahead.
"""

from __future__ import annotations

from bisect import bisect_left
from dataclasses import dataclass

from mergeproof.scenarios.experiment.observe import LaneRows
from mergeproof.scenarios.replay_sumo import SPEED, Results
from mergeproof.strategies.arith import FLOAT
from mergeproof.strategies.params import Params
from mergeproof.strategies.shield import command_lane, inv, reach_gap, safe_step

EPS = 1e-6  # m: the far filter skips a vehicle only this far beyond reach_gap (float rounding)

Ahead = list[tuple[str, float, float]]  # (l_type, gap to its rear bumper, v_l), as command_lane takes


@dataclass(frozen=True)
class Move:
    """A planned lane change made in the coming step: ``vid`` at x (front), speed v, into
    logical lane ``to``.  For that step it counts in both lanes."""

    vid: str
    vtype: str
    x: float
    v: float
    to: int


class Shield:
    """``strategies.shield`` over floats for the vehicles of one run (types by id)."""

    def __init__(self, P: Params, vtypes: dict[str, str]) -> None:
        self.P, self.vtypes = P, vtypes
        self.length = {k: float(t.length) for k, t in P.types.items()}
        self.decel = {k: float(t.decel) for k, t in P.types.items()}
        self.accel = {k: float(t.accel) for k, t in P.types.items()}
        self.l_max = max(self.length.values())
        self.far = max(float(reach_gap(FLOAT, P, k, float(P.v_max))) for k in P.types)

    def ahead(self, rows: LaneRows, res: Results, li: int, x_f: float, vid: str,
              moves: tuple[Move, ...] = ()) -> Ahead:
        """Every vehicle ahead of ``vid`` (front at ``x_f``) in lane ``li`` within reach,
        and every mover into ``li`` ahead of it (it enters during the step)."""
        f_type = self.vtypes[vid]
        reach = float(reach_gap(FLOAT, self.P, f_type, res[vid][SPEED])) + EPS
        out: Ahead = []
        row = rows[li]
        for x_l, lid in row[bisect_left(row, (x_f, vid)):]:
            if lid == vid:
                continue
            if x_l - self.l_max - x_f > reach:
                break  # sorted by x: nobody farther can be within reach
            lt = self.vtypes[lid]
            g = x_l - self.length[lt] - x_f
            if g <= reach:
                out.append((lt, g, res[lid][SPEED]))
        for m in moves:
            if m.to == li and m.vid != vid and m.x > x_f:
                g = m.x - self.length[m.vtype] - x_f
                if g <= reach:
                    out.append((m.vtype, g, m.v))
        return out

    def command(self, vid: str, v_f: float, ahead: Ahead, a: float) -> tuple[float, str | None]:
        """``command_lane``: (acceleration for the step, None or the reason it brakes)."""
        return command_lane(FLOAT, self.P, self.vtypes[vid], v_f, ahead, a)

    def release_ok(self, vid: str, v_f: float, ahead: Ahead) -> bool:
        """Inv with everyone ahead: ``vid`` may leave the shield for its own driving."""
        ft = self.vtypes[vid]
        return all(inv(FLOAT, self.P, ft, lt, g, v_f, vl) for lt, g, vl in ahead)

    def change_block(self, rows: LaneRows, res: Results, m: Move, a_m: float, under: set[str]) -> str | None:
        """None if the planned change ``m`` (its mover holding ``a_m`` for the step) may be
        made; else the reason it is not (module docstring)."""
        P, row = self.P, rows[m.to]
        ahead = self.ahead(rows, res, m.to, m.x, m.vid)
        if not all(safe_step(FLOAT, P, m.vtype, lt, g, m.v, vl, a_m) for lt, g, vl in ahead):
            return "lane_change.ahead"
        unplanned_seen = False
        for x_f, fid in reversed(row[:bisect_left(row, (m.x, m.vid))]):
            if fid == m.vid:
                continue
            g = m.x - self.length[m.vtype] - x_f
            if g > self.far + EPS:
                break  # beyond anyone's reach_gap
            ft, v_f = self.vtypes[fid], res[fid][SPEED]
            if fid in under:
                if not inv(FLOAT, P, ft, m.vtype, g, v_f, m.v):
                    return "lane_change.planned_follower"
            elif not unplanned_seen:
                unplanned_seen = True  # only the nearest: the others have a leader in between
                if not safe_step(FLOAT, P, ft, m.vtype, g, v_f, m.v, self.accel[ft]):
                    return "lane_change.follower"
        return None
