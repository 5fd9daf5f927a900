"""``reference``'s runtime shield in a replay: the proved one of ``strategies/shield.py``
(strategies/DEVIATIONS.md Ref-12), run ModelPlex-style on SUMO's observed state.

At every step boundary, before any command of the plan is sent, ``Shield.before_step``

* checks every planned vehicle f, in whatever lane it is (the acceleration lane
  included), with ``command_lane`` against every vehicle ahead of it there: the plan's
  command for the step if Safe_ρ admits it, else f brakes at b_f and the plan is
  handed back (reasons ``monitor`` / ``outside_invariant``, the shield's own);
* admits a planned lane change due in this step only if the mover is in Safe_ρ of its
  command against every vehicle ahead in the target lane and its new followers there
  are in theirs behind it (``entry``); else the change is not made, the plan is handed back;
* lets a vehicle leave the shield (to SUMO's own driving) only where ``release_ok``
  (Inv against every vehicle ahead) holds; until then it brakes at b_f (``hold``).

The loop carries the orders out (``StepOrders``); the shield keeps its own log, the
result's SPEC §5 ``shield`` list.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from mergeproof.scenarios.replay_metrics import Rows, rounded
from mergeproof.scenarios.replay_sumo import SPEED, Results
from mergeproof.scenarios.replay_tracks import Track
from mergeproof.strategies.arith import FLOAT
from mergeproof.strategies.params import Params
from mergeproof.strategies.shield import command_lane, inv, release_ok, safe_step, step_state

#: Why the shield intervened (SPEC §5 ``shield[].reason``):
#: ``monitor`` — a planned vehicle's command fails Safe_ρ, every pair in Inv: it brakes
#: at b_f (the response the proof assumes), the plan is handed back;
#: ``outside_invariant`` — a planned vehicle has a pair outside Inv (an entry or a cut-in
#: broke its condition): it brakes all the same, the plan is handed back;
#: ``entry`` — a planned lane change due now would break Safe_ρ of the mover or of a new
#: follower: it is not made, the plan is handed back;
#: ``hold`` — a vehicle released by a plan is outside Inv: kept under the shield, braking.
REASONS = ("monitor", "outside_invariant", "entry", "hold")

# Sampled planned speeds carry float noise (~1e-12 m/s), so a piece at exactly a
# vehicle's accel or decel can read as just outside [−b_f, A_f] and fail Safe_ρ's
# actuation conjunct.  Snapping within 1e-6 m/s² moves the vehicle at most 5e-9 m per
# step, far below the ≤ 5.7 mm SUMO's setSpeed(0) stop already differs (shield.command).
A_TOL = 1e-6

#: (type, gap to its rear bumper, speed) of each vehicle ahead of a follower in its lane.
Ahead = list[tuple[str, float, float]]


@dataclass(frozen=True)
class _View:
    """The observed state at a step boundary: SUMO's results, the vehicles by logical lane
    sorted by x (``Metrics.rows``) and each one's (lane, index) there."""

    res: Results
    rows: Rows
    where: dict[str, tuple[int, int]]

    def x(self, vid: str) -> float:
        li, i = self.where[vid]
        return self.rows[li][i][0]


@dataclass
class StepOrders:
    """What the loop carries out before this step's move: ``handback`` (the plan is given
    up, nothing more of it runs), speeds to set (a vehicle braking at b_f under the
    shield) and the vehicles to hand to SUMO's own driving now."""

    handback: bool = False
    brake: dict[str, float] = field(default_factory=dict)
    release: list[str] = field(default_factory=list)


class Shield:
    """The shield of one run: vehicle types and lengths by id, the vehicles it holds
    outside any plan, its log of interventions."""

    def __init__(self, P: Params, vtypes: dict[str, str], lengths: dict[str, float], dt: float) -> None:
        self.P, self.vtypes, self.lengths, self.dt = P, vtypes, lengths, dt
        self.decel = {name: float(vt.decel) for name, vt in P.types.items()}
        self.accel = {name: float(vt.accel) for name, vt in P.types.items()}
        # Vehicles under the shield outside any plan -> whether this hold is logged yet.
        self.held: dict[str, bool] = {}
        self.log: list[dict[str, Any]] = []

    def hand_back(self, ids: list[str]) -> None:
        """``ids`` leave their plan (its end, a new plan without them): they stay under the
        shield until ``before_step`` finds them in Inv (at once, normally)."""
        for vid in ids:
            self.held.setdefault(vid, False)

    def planned(self, ids: list[str]) -> None:
        """``ids`` are in the plan now in force: its commands, checked every step, drive them."""
        for vid in ids:
            self.held.pop(vid, None)

    def _note(self, t: float, vid: str, reason: str) -> None:
        self.log.append({"t": rounded(t), "vehicle": vid, "reason": reason})

    def _brake(self, vid: str, v: float) -> float:
        # −b_f for the step; below b_f·dt the vehicle stops inside it, which SUMO's
        # ballistic setSpeed(0) executes up to b_f·dt²/8 farther (shield.command).
        return max(0.0, v - self.decel[self.vtypes[vid]] * self.dt)

    def accel_of(self, tr: Track, k: int, v: float) -> float:
        """The plan's command for the move from step k − 1 to k: setSpeed to the planned
        speed under the ballistic update is that constant acceleration from the observed
        speed ``v`` (what SUMO executes, so what the shield must check)."""
        a = (tr.pv[k - tr.k0] - v) / self.dt
        vt = self.vtypes[tr.id]
        lo, hi = -self.decel[vt], self.accel[vt]
        if lo - A_TOL < a < lo:
            return lo
        if hi < a < hi + A_TOL:
            return hi
        return a

    def _ahead(self, view: _View, vid: str) -> Ahead:
        """Every vehicle ahead of ``vid`` in its lane, nearest first."""
        lengths, vtypes, res = self.lengths, self.vtypes, view.res
        li, i = view.where[vid]
        row = view.rows[li]
        x_f = row[i][0]
        return [(vtypes[lid], x - lengths[lid] - x_f, res[lid][SPEED]) for x, lid in row[i + 1:]]

    def before_step(self, k: int, res: Results, rows: Rows, tracks: dict[str, Track]) -> StepOrders:
        """The shield's orders for the move from step k − 1 to k, read in the state at
        k − 1 (``res``, ``rows``: sorted by x per logical lane) under the plan ``tracks``."""
        t = (k - 1) * self.dt
        where = {vid: (li, i) for li, row in enumerate(rows) for i, (_, vid) in enumerate(row)}
        view = _View(res, rows, where)
        out = StepOrders()
        failed: list[str] = []
        for tr in tracks.values():
            if tr.id not in res:
                continue
            v = res[tr.id][SPEED]
            ahead = self._ahead(view, tr.id)
            _, why = command_lane(FLOAT, self.P, self.vtypes[tr.id], v, ahead, self.accel_of(tr, k, v))
            if why is not None:
                self._note(t, tr.id, why)
                out.brake[tr.id] = self._brake(tr.id, v)
                failed.append(tr.id)
        blocked = None
        if not failed:
            due = [tr for tr in tracks.values() if k >= tr.k_switch and not tr.requested and tr.id in res
                   and tr.li_to != tr.li_from]
            blocked = next((tr.id for tr in due if not self._entry_ok(tr, k, view, tracks, due)), None)
            if blocked is not None:
                self._note(t, blocked, "entry")
        if failed or blocked is not None:
            out.handback = True
            for vid in tracks:
                # A vehicle braking now has its intervention logged; it is reconsidered
                # at the next boundary (braking keeps Inv, so it is normally let go then).
                self.held[vid] = vid in failed
        self._held_step(t, view, out)
        return out

    def _held_step(self, t: float, view: _View, out: StepOrders) -> None:
        """Each vehicle held outside a plan: released where Inv holds against every vehicle
        ahead, else it brakes at b_f.  Holding its speed instead would need Safe_ρ(0),
        which contains Inv: a held vehicle in Inv is released, so outside Inv the shield's
        only response is −b_f (``command_lane`` answers that; nothing is proved from
        outside Inv, braking is still what brings σ_f back)."""
        for vid in list(self.held):
            if vid in out.brake:
                continue
            r = view.res.get(vid)
            if r is None:
                del self.held[vid]  # left the network
                continue
            v = r[SPEED]
            if release_ok(FLOAT, self.P, self.vtypes[vid], v, self._ahead(view, vid)):
                out.release.append(vid)
                del self.held[vid]
                continue
            if not self.held[vid]:
                self._note(t, vid, "hold")
                self.held[vid] = True
            out.brake[vid] = self._brake(vid, v)

    def _entry_ok(self, tr: Track, k: int, view: _View, tracks: dict[str, Track], due: list[Track]) -> bool:
        """Whether ``tr``'s lane change, due in this step, may be made.

        SUMO makes a lane change after the step's move, so each pair the mover forms
        first exists at the boundary k.  The shield docstring's mid-step entry: read at
        k − 1, with the commands of the step fixed, a pair whose follower satisfies
        Safe_ρ of its command now holds Inv at every instant of the step and at k,
        whatever the leader does (part a of the proof) — as if the pair already existed.
        So, at k − 1, in the target lane: the mover in Safe_ρ of its command against every
        vehicle ahead of it; every planned vehicle behind it in Inv at k (both commands
        known, so predicted exactly by ``step_state``); the unplanned vehicle right behind
        it in Safe_ρ of its A, with its own type's parameters (the braking model's
        responsible driver may do anything in [−b, A] in the step, and Safe_ρ grows with
        the command, so A covers every choice; vehicles farther back follow that one).
        From k on the shield watches the new pairs like any other.  Other movers due
        into the same lane count as already there (their own checks see this one).
        """
        P, vtypes, lengths, res = self.P, self.vtypes, self.lengths, view.res
        c_type = vtypes[tr.id]
        v0 = res[tr.id][SPEED]
        a_c = self.accel_of(tr, k, v0)
        x_now = view.x(tr.id)
        x_c, v_c = self._next(x_now, v0, a_c)
        others = [(view.x(o.id), o.id) for o in due if o is not tr and o.li_to == tr.li_to]
        lane = sorted([*view.rows[tr.li_to], *others])
        behind = [(x, vid) for x, vid in lane if x <= x_now]
        for x, vid in lane[len(behind):]:
            g = x - lengths[vid] - x_now
            if not safe_step(FLOAT, P, c_type, vtypes[vid], g, v0, res[vid][SPEED], a_c):
                return False
        for j, (x, vid) in enumerate(reversed(behind)):
            f_type, v = vtypes[vid], res[vid][SPEED]
            if vid in tracks:
                x_f, v_f = self._next(x, v, self.accel_of(tracks[vid], k, v))
                ok = inv(FLOAT, P, f_type, c_type, x_c - lengths[tr.id] - x_f, v_f, v_c)
            elif j == 0:
                g = x_now - lengths[tr.id] - x
                ok = safe_step(FLOAT, P, f_type, c_type, g, v, v0, self.accel[f_type])
            else:
                continue  # an unplanned vehicle farther back has the one in between as its leader
            if not ok:
                return False
        return True

    def _next(self, x: float, v: float, a: float) -> tuple[float, float]:
        """(x, v) one step on at the constant command a, speed clamped in [0, v_max]."""
        return step_state(FLOAT, self.P, x, v, a, self.dt)
