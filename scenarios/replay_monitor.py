"""``reference``'s runtime monitor in a replay (strategies/DEVIATIONS.md Ref-12).

The proofs assume that traffic a plan leaves out keeps its lane and its speed.  The
monitor watches that assumption and says when it has failed; the run loop then hands
the plan back.  Its whole interface is ``Monitor.gate`` (before a step) and
``Monitor.watch`` (after it), each answering with an ``Intervention`` or None, so a
proved shield can take its place without touching the loop.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

from scenarios.replay_sumo import SPEED, Results
from scenarios.replay_tracks import Track
from strategies.arith import FLOAT
from strategies.params import Params
from strategies.safety import recoverable

REASONS = ("unsafe_leader", "intruder", "blocked_change")


@dataclass(frozen=True)
class Intervention:
    """The monitor hands the plan back because of ``vehicle``: the planned follower
    (``unsafe_leader``), the vehicle that changed lanes into a planned change's way
    (``intruder``), or the planned changer whose lane change is not made
    (``blocked_change``)."""

    vehicle: str
    reason: str


class Observed(Protocol):
    """What the monitor reads of the last step's measurement (``replay_metrics.Metrics``)."""

    rows: tuple[list[tuple[float, str]], ...]  # per logical lane, (x, id) sorted by x
    lane_of: dict[str, int]  # logical lane index of every vehicle
    moved: list[str]  # vehicles outside the plan that changed lanes in the last step


class Monitor:
    """Ref-12 for one run: vehicle lengths and comfortable decelerations by id."""

    def __init__(self, P: Params, lengths: dict[str, float], decel: dict[str, float], dt: float) -> None:
        self.P = P
        self.s_safe = float(P.S_safe)
        self.lengths = lengths
        self.decel = decel
        self.dt = dt

    def gate(self, k: int, tracks: dict[str, Track], seen: Observed, res: Results) -> Intervention | None:
        """Before step ``k``: a planned lane change due now that would be unsafe."""
        for tr in tracks.values():
            if k >= tr.k_switch and not tr.requested and self._blocked_change(tr, k, seen, res, tracks):
                return Intervention(tr.id, "blocked_change")
        return None

    def watch(self, k: int, tracks: dict[str, Track], seen: Observed, res: Results) -> Intervention | None:
        """After step ``k``: an unplanned leader too close to follow, or an intruder."""
        f = self._unsafe_leader(tracks, seen, res)
        if f:
            return Intervention(f, "unsafe_leader")
        vid = self._intruder(k, tracks, seen, res)
        if vid:
            return Intervention(vid, "intruder")
        return None

    def _unsafe_leader(self, tracks: dict[str, Track], seen: Observed, res: Results) -> str | None:
        """Traffic outside a plan keeps its speed.  A planned vehicle follows its plan
        blind, so as soon as the leader it has in its lane is *not* in the plan and the
        planned vehicle could no longer keep S_safe behind it braking at its comfortable
        decel (gap − S_safe < (v_f − v_l)² / 2 b_f), the assumption has failed: the id of
        that planned follower, else None."""
        for row in seen.rows:
            for (xf, f), (xl, lead) in zip(row, row[1:], strict=False):
                if f not in tracks or lead in tracks:
                    continue
                gap = xl - self.lengths[lead] - xf
                if not recoverable(FLOAT, self.P, gap, res[f][SPEED] - res[lead][SPEED], self.decel[f]):
                    return f
        return None

    def _unsafe_pair(self, c: str, x_c: float, v_c: float, o: str, x_o: float, v_o: float) -> bool:
        """Whether ``c`` and ``o`` side by side in one lane (front positions x, speeds v)
        break S_safe or recoverability (``strategies.safety.recoverable``), whichever of
        the two is behind."""
        lead, follow = ((o, x_o, v_o), (c, x_c, v_c)) if x_o > x_c else ((c, x_c, v_c), (o, x_o, v_o))
        gap = lead[1] - self.lengths[lead[0]] - follow[1]
        dv = follow[2] - lead[2]
        return gap < self.s_safe or not recoverable(FLOAT, self.P, gap, dv, self.decel[follow[0]])

    def _intruder(self, k: int, tracks: dict[str, Track], seen: Observed, res: Results) -> str | None:
        """Traffic outside a plan keeps its lane.  A vehicle outside the plan that changed
        lanes into the target lane of a planned lane change still to come, and that (at
        constant speed) would then be in the changer's way, invalidates the plan: its
        id, else None.  Checked when it moves, not when the changer gets there, so that
        R is asked again while it still can merge."""
        for vid in seen.moved:
            li, v = seen.lane_of[vid], res[vid][SPEED]
            x = next(x for x, w in seen.rows[li] if w == vid)
            for tr in tracks.values():
                if tr.requested or tr.li_to != li or tr.li_to == tr.li_from:
                    continue
                i = tr.k_switch - tr.k0
                if i >= len(tr.px):
                    continue  # the change falls after the horizon: this run never makes it
                ahead = (tr.k_switch - k) * self.dt
                if self._unsafe_pair(tr.id, tr.px[i], tr.pv[i], vid, x + v * ahead, v):
                    return vid
        return None

    def _blocked_change(
        self, tr: Track, k: int, seen: Observed, res: Results, tracks: dict[str, Track]
    ) -> bool:
        """The gate on a planned lane change, asked one step before it is carried out:
        the plan assumed the target lane holds only what it planned for, so if a vehicle
        outside the plan is the changer's neighbour there, the change must keep S_safe
        and be recoverable on both sides, else it is not made."""
        x_c, v_c = tr.px[k - tr.k0], tr.pv[k - tr.k0]
        lead: tuple[float, str] | None = None
        follow: tuple[float, str] | None = None
        for x, vid in seen.rows[tr.li_to]:  # sorted by position (``Metrics._gaps``)
            if vid == tr.id:
                continue
            if x <= x_c:
                follow = (x, vid)
            elif lead is None:
                lead = (x, vid)
        for nb in (lead, follow):
            if nb is not None and nb[1] not in tracks:
                v = res[nb[1]][SPEED]  # outside the plan: assumed to keep its speed over the step
                if self._unsafe_pair(tr.id, x_c, v_c, nb[1], nb[0] + v * self.dt, v):
                    return True
        return False
