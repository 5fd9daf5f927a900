"""The conditions ``reference`` checks on every candidate plan before it commits (trusted core).

Each condition is branch-free: it is one boolean of the arithmetic, so over z3 terms
the whole check is a single guard, and over floats a list of named verdicts.
Speeds are checked at every breakpoint; since speed is piecewise linear that bounds
it everywhere, so the unclamped ``pieces`` used for the gaps are the physical motion.
"""

from __future__ import annotations

from .arith import Arith, Bool, Num
from .kinematics import Piece, common, gaps_hold
from .params import Params
from .plan import Plan


def occupancy(ar: Arith, P: Params, plan: Plan, vid: str, lane: str) -> tuple[Num, Num | None] | None:
    """[enter, leave) of ``vid`` in ``lane``, widened by one simulation step on the lane
    it leaves: a replay executes a lane change at the first step at or after its instant."""
    vp = plan.vehicle(vid)
    zero = ar.num(0)
    if vp.lane == lane:
        return (zero, None if vp.lane_change is None else vp.lane_change + ar.num(P.step))
    if vp.to_lane == lane:
        return (vp.lane_change, None)
    return None


def lane_pairs(plan: Plan) -> list[tuple[str, str, str]]:
    """(lane, leader, follower) for every ordered pair of a lane's front-to-back order."""
    return [(lane, ids[i], ids[j]) for lane, ids in plan.order.items()
            for i in range(len(ids)) for j in range(i + 1, len(ids))]


def conditions(ar: Arith, P: Params, plan: Plan) -> list[tuple[str, Bool]]:
    """Named conditions; ``reference`` commits to ``plan`` only if all hold."""
    zero, v_max = ar.num(0), ar.num(P.v_max)
    out: list[tuple[str, Bool]] = []
    for vp in plan.vehicles:
        vt = P.types[vp.vtype]
        acc = [ar.and_(ar.le(ar.num(-vt.decel), a), ar.le(a, ar.num(vt.accel))) for _, a in vp.traj.segments]
        out.append((f"actuation:{vp.id}", ar.and_(*acc)))
        speeds = [pc.v for pc in vp.traj.pieces(ar)]
        out.append((f"speed:{vp.id}", ar.and_(*[ar.and_(ar.le(zero, v), ar.le(v, v_max)) for v in speeds])))
    if plan.merge_time is not None:
        vm, xm = plan.v_merge, plan.merge_x
        out.append(("speed.merge", ar.and_(ar.le(ar.num(P.v_min), vm), ar.le(vm, v_max))))
        out.append(("lane.end", ar.and_(ar.le(zero, xm), ar.le(xm + vm * ar.num(P.step), ar.num(P.L_b)))))
    # The plan holds its vehicles until H = t_merge + plan_hold (a plan without a merge:
    # for ever); gaps are checked up to H, and at H each pair must be one the follower's
    # own driving can take over.
    H = None if plan.merge_time is None else plan.merge_time + ar.num(P.plan_hold)
    for lane, lead, follow in lane_pairs(plan):
        oa, ob = occupancy(ar, P, plan, lead, lane), occupancy(ar, P, plan, follow, lane)
        lo, hi = common(ar, *oa, *ob)  # type: ignore[misc]
        if H is not None:
            hi = H if hi is None else ar.min(hi, H)
        lv, fv = plan.vehicle(lead), plan.vehicle(follow)
        # The formulas plan gaps to S_safe + plan_margin; checking at half the margin keeps
        # float rounding from flipping the decision (the proofs use S_safe itself).
        ok = gaps_hold(ar, lv.traj, fv.traj, ar.num(P.types[lv.vtype].length), lo, hi,
                       ar.num(P.S_safe + P.plan_margin / 2))
        nonempty = ar.lt(lo, hi) if hi is not None else ar.le(lo, lo)
        out.append((f"gap:{lane}:{follow}->{lead}", ar.or_(ar.not_(nonempty), ok)))
        if H is not None and oa[1] is None and ob[1] is None:  # both still in the lane at H
            out.append((f"handover:{lane}:{follow}->{lead}", recoverable(
                ar, P, lv.traj.pieces(ar)[-1], fv.traj.pieces(ar)[-1], ar.num(P.types[lv.vtype].length),
                ar.num(P.types[fv.vtype].decel), H)))
    return out


def recoverable(ar: Arith, P: Params, lead: Piece, follow: Piece, length: Num, decel: Num, t: Num) -> Bool:
    """At t the follower, braking at its comfortable ``decel`` behind a leader that keeps
    its speed, still stays S_safe behind: g − S_safe ≥ (v_f − v_l)² / (2 b_f) when it is
    closing in (the pieces are the last ones, valid at t)."""
    g = lead.position(ar, t) - length - follow.position(ar, t)
    dv = follow.speed(ar, t) - lead.speed(ar, t)
    return ar.or_(ar.le(dv, ar.num(0)), ar.le(dv * dv, 2 * decel * (g - ar.num(P.S_safe))))


def plan_ok(ar: Arith, P: Params, plan: Plan) -> Bool:
    return ar.and_(*[c for _, c in conditions(ar, P, plan)])


def failing(ar: Arith, P: Params, plan: Plan) -> list[str]:
    """Names of the conditions a concrete plan breaks (diagnostics)."""
    return [name for name, c in conditions(ar, P, plan) if not c]
