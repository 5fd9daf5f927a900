"""Running plans side by side: an adopted plan's bookkeeping (``Active``), the cross-plan
check ``compatible`` and when a plan ends (``last_time``).

The controller checks a plan's own pairs and its pairs with the traffic it leaves out;
``compatible`` adds the pairs between two plans decided at different instants, with the
same occupancy (``strategies.safety.occupancy``) and spacing (``check_spacing``) the
controller uses, so two running plans are held to the standard of one.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from strategies.arith import FLOAT
from strategies.kinematics import Trajectory, gaps_hold
from strategies.params import Params
from strategies.plan import Plan
from strategies.safety import check_spacing, occupancy, recoverable

RELEASE_AFTER = 1.0  # s after a plan's last breakpoint / lane change
# Plans hold their vehicles until t_merge + min(Params.plan_hold, HOLD_CAP).  Releasing
# before plan_hold keeps the controller's guarantees: after t_merge every planned speed
# is constant, so the gaps checked up to plan_hold hold before it and a pair that is
# recoverable then (Ref-11) is recoverable earlier (same speeds, a larger gap).  Holding
# the full 30 s in traffic keeps slowed vehicles slow long enough to block the next plans.
HOLD_CAP = 10.0
HOLD_MAX = 20.0  # s: a running plan is held at most this long beyond its own release


@dataclass
class Active:
    """An adopted plan while its vehicles follow it."""

    target: str
    plan: Plan
    ids: set[str]  # vehicles it still controls (another plan may take one over)
    t_dec: float
    release_at: float
    release0: float  # as adopted; holds extend ``release_at`` by at most HOLD_MAX


def rebase(tr: Trajectory, tau: float) -> Trajectory:
    """The trajectory ``tr`` seen from its time ``tau`` on (time 0 = ``tau``), floats
    (the states carried across breakpoints as in ``Trajectory.pieces``)."""
    segs = [(float(t0), float(a)) for t0, a in tr.segments]
    x, v = float(tr.x0), float(tr.v0)
    i = 0
    while i + 1 < len(segs) and segs[i + 1][0] <= tau:
        d = segs[i + 1][0] - segs[i][0]
        x, v = x + v * d + 0.5 * segs[i][1] * d * d, v + segs[i][1] * d
        i += 1
    d = tau - segs[i][0]
    a = segs[i][1]
    return Trajectory(x + v * d + 0.5 * a * d * d, v + a * d,
                      ((0.0, a), *((t0 - tau, b) for t0, b in segs[i + 1:])))


Occupancy = list[tuple[str, Trajectory, float, float | None]]


def occupancies(plan: Plan, tau: float, P: Params, ids: set[str] | None = None) -> dict[str, Occupancy]:
    """Per lane: (vehicle, trajectory from ``tau`` on, enter, leave), seen ``tau`` s after the
    plan's decision, by ``strategies.safety.occupancy``; only the vehicles in ``ids`` if given."""
    out: dict[str, Occupancy] = {}
    for vp in plan.vehicles:
        if ids is not None and vp.id not in ids:
            continue
        tr = rebase(vp.traj, tau)
        for lane in dict.fromkeys(x for x in (vp.lane, vp.to_lane) if x is not None):
            occ = occupancy(FLOAT, P, plan, vp.id, lane)
            if occ is None:
                continue
            enter, leave = float(occ[0]) - tau, None if occ[1] is None else float(occ[1]) - tau
            if leave is not None and leave <= 0.0:
                continue  # it has left this lane already
            out.setdefault(lane, []).append((vp.id, tr, max(enter, 0.0), leave))
    return out


OCC_CACHE: dict[Any, dict[str, Occupancy]] = {}  # cleared at every decision (``decide.ask``)


def compatible(new: Plan, old: Plan, tau_old: float, horizon: float, P: Params,
               old_ids: set[str] | None = None, tau_new: float = 0.0,
               new_ids: set[str] | None = None) -> bool:
    """Every same-lane pair of one vehicle of ``new`` (decided ``tau_new`` s ago, default
    now) and one of ``old`` (decided ``tau_old`` s ago) keeps the check spacing of
    ``strategies.safety`` on [0, horizon] (s from now), closed form (``gaps_hold``);
    the leader is the vehicle ahead when both first share the lane.  At the horizon (the
    earlier release, when both still share the lane) the pair must also be one the
    follower's own driving can take over: ``handover_ok``.  Only the vehicles in
    ``old_ids`` / ``new_ids`` if given (those the plans still control)."""
    s = check_spacing(FLOAT, P)
    a = occupancies(new, tau_new, P, new_ids)
    key = (id(old), round(tau_old, 6), None if old_ids is None else frozenset(old_ids))
    b = OCC_CACHE.get(key)
    if b is None:
        b = OCC_CACHE[key] = occupancies(old, tau_old, P, old_ids)
    for lane, rows in a.items():
        for vid, tv, a0, a1 in rows:
            for wid, tw, b0, b1 in b.get(lane, ()):
                lo = max(a0, b0)
                hi = min(x for x in (a1, b1, horizon) if x is not None)
                if hi <= lo:
                    continue
                xv, xw = tv.position(FLOAT, lo), tw.position(FLOAT, lo)
                lead, follow, lid = (tv, tw, vid) if xv >= xw else (tw, tv, wid)
                vt = (new if lid == vid else old).vehicle(lid).vtype
                if not gaps_hold(FLOAT, lead, follow, float(P.types[vt].length), lo, hi, s):
                    return False
                if hi == horizon:
                    ft = (old if lid == vid else new).vehicle(wid if lid == vid else vid).vtype
                    g = lead.position(FLOAT, hi) - float(P.types[vt].length) - follow.position(FLOAT, hi)
                    if not handover_ok(P, g, follow.speed(FLOAT, hi), lead.speed(FLOAT, hi), ft, vt):
                        return False
    return True


def handover_ok(P: Params, gap: float, v_f: float, v_l: float, t_f: str, t_l: str) -> bool:
    """A pair IDM can take over: a follower closing in on its leader can still match the
    leader's speed braking at its Table 1 deceleration and stay S_safe behind
    (``strategies.safety.recoverable``), here for pairs of two plans."""
    return recoverable(FLOAT, P, gap, v_f - v_l, float(P.types[t_f].decel))


def last_time(p: Plan, P: Params | None = None) -> float:
    """A plan's last breakpoint or lane change (s after its decision), or, when the
    controller's parameters fix how long a plan holds its vehicles after the merge
    (``Params.plan_hold``: its gaps are checked up to then), t_merge + plan_hold."""
    last = max([float(s) for vp in p.vehicles for s, _ in vp.traj.segments]
               + [float(vp.lane_change) for vp in p.vehicles if vp.lane_change is not None] + [0.0])
    hold = getattr(P, "plan_hold", None)
    if hold is not None and p.merge_time is not None:
        return max(last, float(p.merge_time) + min(float(hold), HOLD_CAP) - RELEASE_AFTER)
    return last
