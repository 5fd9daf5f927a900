"""The conditions ``reference`` checks on every candidate plan before it commits (trusted core).

Each condition is branch-free: it is one boolean of the arithmetic, so over z3 terms
the whole check is a single guard, and over floats a list of named verdicts.
Speeds are checked at every breakpoint; since speed is piecewise linear that bounds
it everywhere, so the unclamped ``pieces`` used for the gaps are the physical motion.
"""

from __future__ import annotations

from .arith import Arith, Bool, Num
from .kinematics import common, gaps_hold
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


def check_spacing(ar: Arith, P: Params) -> Num:
    """The spacing the plan check demands.  The formulas plan gaps to S_safe +
    plan_margin; checking at half the margin keeps float rounding from flipping the
    decision; the proofs are against S_safe itself."""
    return ar.num(P.S_safe + P.plan_margin / 2)


def recoverable(ar: Arith, P: Params, gap: Num, dv: Num, decel: Num) -> Bool:
    """A follower closing in at dv = v_f − v_l on a leader that keeps its speed can still
    keep S_safe braking at its comfortable ``decel``: gap − S_safe ≥ dv² / (2 decel).
    The proofs' domain demands it of the initial state, the replay's runtime monitor
    (Ref-12) of a planned vehicle behind traffic outside its plan, the experiment of a
    hand-over between two plans."""
    return ar.or_(ar.le(dv, ar.num(0)), ar.le(dv * dv, 2 * decel * (gap - ar.num(P.S_safe))))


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
    # Gaps are checked for every t >= 0 under the plan's final speeds, not only until the
    # plan hands its vehicles back (t_merge + plan_hold): so no planned follower is closing
    # in on its leader when its own driving takes over, and the proofs' horizon is covered.
    for lane, lead, follow in lane_pairs(plan):
        oa, ob = occupancy(ar, P, plan, lead, lane), occupancy(ar, P, plan, follow, lane)
        lo, hi = common(ar, *oa, *ob)  # type: ignore[misc]
        lv, fv = plan.vehicle(lead), plan.vehicle(follow)
        ok = gaps_hold(ar, lv.traj, fv.traj, ar.num(P.types[lv.vtype].length), lo, hi, check_spacing(ar, P))
        nonempty = ar.lt(lo, hi) if hi is not None else ar.le(lo, lo)
        out.append((f"gap:{lane}:{follow}->{lead}", ar.or_(ar.not_(nonempty), ok)))
    return out


def plan_ok(ar: Arith, P: Params, plan: Plan) -> Bool:
    return ar.and_(*[c for _, c in conditions(ar, P, plan)])


def failing(ar: Arith, P: Params, plan: Plan) -> list[str]:
    """Names of the conditions a concrete plan breaks (diagnostics)."""
    return [name for name, c in conditions(ar, P, plan) if not c]
