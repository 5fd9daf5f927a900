"""The conditions ``reference`` checks on every candidate plan before it commits (trusted core).

Each condition is branch-free: it is one boolean of the arithmetic, so over z3 terms
the whole check is a single guard, and over floats a list of named verdicts.
Speeds are checked at every breakpoint; since speed is piecewise linear that bounds
it everywhere, so the unclamped ``pieces`` used for the gaps are the physical motion.
"""

from __future__ import annotations

import functools
from collections.abc import Iterator
from fractions import Fraction

from .arith import Arith, Bool, Num
from .kinematics import MAX_SEGMENTS, Trajectory, common, gaps_hold
from .params import Params
from .plan import LANES, Plan, VehiclePlan
from .shield import rooms_hold
from .state import MergeState, Vehicle

#: Prefix of the names of the checks on a finished plan (the proofs slice by it).
PLAN_CHECK = "plan."


def horizon(ar: Arith, P: Params, plan: Plan) -> Num | None:
    """H = t_merge + plan_hold: the plan hands its vehicles back to their own driving
    then (Ref-11), and the proofs' post-merge horizon ends there.  None: no merge."""
    return None if plan.merge_time is None else plan.merge_time + ar.num(P.plan_hold)


def occupancy(ar: Arith, P: Params, plan: Plan, vid: str, lane: str) -> tuple[Num, Num | None] | None:
    """[enter, leave) of ``plan``'s vehicle ``vid`` in ``lane`` (``lane_occupancy``)."""
    return lane_occupancy(ar, P, plan.vehicle(vid), lane)


def lane_occupancy(ar: Arith, P: Params, vp: VehiclePlan, lane: str) -> tuple[Num, Num | None] | None:
    """[enter, leave) of ``vp`` in ``lane`` (leave None: for good), widened by one
    simulation step on the lane it leaves: a replay executes a lane change at the first
    step at or after its instant."""
    if vp.lane == lane:
        return (ar.num(0), None if vp.lane_change is None else vp.lane_change + ar.num(P.step))
    if vp.to_lane == lane:
        return (vp.lane_change, None)
    return None


def stays(vp: VehiclePlan, lane: str) -> bool:
    """Does ``vp`` still use ``lane`` at the hand-over (a fact of the plan's structure)?"""
    return (vp.lane == lane and vp.lane_change is None) or vp.to_lane == lane


def check_spacing(ar: Arith, P: Params) -> Num:
    """The spacing the plan check demands.  The formulas plan gaps to S_safe +
    plan_margin; checking at half the margin keeps float rounding from flipping the
    decision; the proofs are against S_safe itself."""
    return ar.num(spacing(P))


@functools.lru_cache(maxsize=256)
def spacing(P: Params) -> Fraction:
    """``check_spacing``'s value, exactly (memoised: the float check asks for it per pair)."""
    return P.S_safe + P.plan_margin / 2


def recoverable(ar: Arith, P: Params, gap: Num, dv: Num, decel: Num) -> Bool:
    """A follower closing in at dv = v_f − v_l on a leader that keeps its speed can still
    keep S_safe braking at ``decel``: gap − S_safe ≥ dv² / (2 decel).
    The proofs' domain demands it of the initial state, the replay's runtime monitor
    (Ref-12) of a planned vehicle behind traffic outside its plan, the experiment of a
    hand-over between two plans."""
    return ar.or_(ar.le(dv, ar.num(0)), ar.le(dv * dv, 2 * decel * (gap - ar.num(P.S_safe))))


def floor_waived(ar: Arith, P: Params, vtype: str, x0: Num, v0: Num) -> Bool:
    """Eq (15)'s floor v_min is out of R's reach (DEVIATIONS Ref-17): from (x0, v0),
    slower than v_min, speeding up at A_R from the lane start (Eq (14)) it would reach
    v_min where it could no longer stop before L_b after a refused entry (Ref-14) —
    x0⁺ + (v_min² − v0²) / 2A_R + v_min ρ + v_min² / 2b_R > L_b.  Then no merge is
    admissible at all, and an R stopped there (a hand-back of the shield) would block
    the ramp for good; it may merge slower than v_min, every gap obligation kept."""
    half_accel, half_decel = halved(P, vtype)
    v_min = ar.num(P.v_min)
    x_start = ar.max(x0, ar.num(0))
    need = (x_start + (v_min * v_min - v0 * v0) * ar.num(half_accel)
            + v_min * ar.num(P.step) + v_min * v_min * ar.num(half_decel))
    return ar.and_(ar.lt(v0, v_min), ar.lt(ar.num(P.L_b), need))


@functools.lru_cache(maxsize=256)
def halved(P: Params, vtype: str) -> tuple[Fraction, Fraction]:
    """1 / 2A and 1 / 2b of a type, exactly (memoised, as ``spacing``)."""
    t = P.types[vtype]
    return 1 / (2 * t.accel), 1 / (2 * t.decel)


def lane_pairs(plan: Plan) -> list[tuple[str, str, str]]:
    """(lane, leader, follower) for every ordered pair of a lane's front-to-back order."""
    return [(lane, ids[i], ids[j]) for lane, ids in plan.order.items()
            for i in range(len(ids)) for j in range(i + 1, len(ids))]


def conditions(ar: Arith, P: Params, plan: Plan) -> Iterator[tuple[str, Bool]]:
    """Named conditions; ``reference`` commits to ``plan`` only if all hold.  Lazily,
    cheapest first (the pair checks last): a concrete caller that stops at the first
    failure, as ``case_logic`` does, builds nothing after it."""
    zero, v_max = ar.num(0), ar.num(P.v_max)
    for vp in plan.vehicles:
        vt = P.types[vp.vtype]
        acc = [ar.and_(ar.le(ar.num(-vt.decel), a), ar.le(a, ar.num(vt.accel))) for _, a in vp.traj.segments]
        yield f"actuation:{vp.id}", ar.and_(*acc)
        speeds = [pc.v for pc in vp.traj.pieces(ar)]
        yield f"speed:{vp.id}", ar.and_(*[ar.and_(ar.le(zero, v), ar.le(v, v_max)) for v in speeds])
    if plan.merge_time is not None:
        vm, xm = plan.v_merge, plan.merge_x
        R = plan.vehicle(plan.order["ramp"][0])
        waived = floor_waived(ar, P, R.vtype, R.traj.x0, R.traj.v0)
        yield "speed.merge", ar.and_(ar.or_(ar.le(ar.num(P.v_min), vm), waived), ar.le(vm, v_max))
        # Ref-14: if the shield refuses R's entry at the last step (traffic outside the plan
        # did not behave as predicted), R must still be able to stop before L_b.
        b = P.types[R.vtype].decel
        stop = xm + vm * ar.num(P.step) + vm * vm * ar.num(1 / (2 * b))
        yield "lane.end", ar.and_(ar.le(zero, xm), ar.le(stop, ar.num(P.L_b)))
    # Between planned vehicles gaps are checked for every t >= 0 under the plan's final
    # speeds, not only until the hand-over (t_merge + plan_hold): so no planned follower is
    # closing in on its leader when its own driving takes over.  Final speeds the plan
    # orders on purpose are ordered with a margin (Ref-13), so the test of the unbounded
    # tail is not decided by rounding.
    # The braking model (SPEC §7): the follower keeps Room_ρ (``strategies.shield``) along
    # the predicted motion, so the runtime shield stays silent while traffic behaves as
    # predicted and, by the ``shield`` proof, keeps S_safe whatever it does instead.
    for lane, lead, follow in lane_pairs(plan):
        lv, fv = plan.vehicle(lead), plan.vehicle(follow)
        yield f"gap:{lane}:{follow}->{lead}", pair_holds(ar, P, plan, lv, fv, lane, None)
        yield f"room:{lane}:{follow}->{lead}", pair_holds(ar, P, plan, lv, fv, lane, None, room=True)


def pair_interval(ar: Arith, P: Params, plan: Plan, lv: VehiclePlan, fv: VehiclePlan, lane: str,
                  H: Num | None, committed: bool = False) -> tuple[Num, Num | None]:
    """Where both are in ``lane``, until H (None: for good); a vehicle outside the plan is
    in ``lane`` throughout, unless ``committed``: then it follows its own lanes
    (``lane_occupancy``).  The interval of ``pair_holds`` (and of the proofs' closed form)."""
    def occ(v: VehiclePlan) -> tuple[Num, Num | None]:
        if v.id not in plan.ids:
            o = lane_occupancy(ar, P, v, lane) if committed else None
            return (ar.num(0), None) if o is None else o
        o = occupancy(ar, P, plan, v.id, lane)
        if o is None:  # a caller's slip, not a pair that never meets: refuse, do not pass
            raise ValueError(f"{v.id} never uses lane {lane}")
        return o

    lo, hi = common(ar, *occ(lv), *occ(fv))
    if H is not None:
        hi = H if hi is None else ar.min(hi, H)
    return lo, hi


def pair_holds(ar: Arith, P: Params, plan: Plan, lv: VehiclePlan, fv: VehiclePlan, lane: str,
               H: Num | None, room: bool = False, committed: bool = False) -> Bool:
    """``fv`` keeps the check spacing behind ``lv`` wherever both are in ``lane`` until H
    (None: for good), in closed form; a vehicle outside the plan is in ``lane`` throughout
    (``committed``: in its own lanes, ``pair_interval``).
    ``room``: and Room_ρ of ``fv`` at that spacing (``shield.rooms_hold``, the braking
    model's plan-time condition)."""
    lo, hi = pair_interval(ar, P, plan, lv, fv, lane, H, committed)
    L = ar.num(P.types[lv.vtype].length)
    if room:
        ok = rooms_hold(ar, P, lv.traj, fv.traj, L, lo, hi, fv.vtype, lv.vtype, None, check_spacing(ar, P))
    else:
        ok = gaps_hold(ar, lv.traj, fv.traj, L, lo, hi, check_spacing(ar, P))
    nonempty = ar.lt(lo, hi) if hi is not None else ar.le(lo, lo)
    return ar.or_(ar.not_(nonempty), ok)


def handover(ar: Arith, P: Params, lv: VehiclePlan, fv: VehiclePlan, H: Num) -> Bool:
    """At the hand-over H the follower can still keep S_safe braking at its decel
    (``recoverable``, what the domain demands of an initial state)."""
    gap, vf, vl = gap_at(ar, P, lv, fv, H)
    return recoverable(ar, P, gap, vf - vl, ar.num(P.types[fv.vtype].decel))


def gap_at(ar: Arith, P: Params, lv: VehiclePlan, fv: VehiclePlan, t: Num) -> tuple[Num, Num, Num]:
    """(bumper-to-bumper gap, v_f, v_l) of ``fv`` behind ``lv`` at instant t (unclamped)."""
    (xl, vl), (xf, vf) = lv.traj.at(ar, t), fv.traj.at(ar, t)
    return xl - ar.num(P.types[lv.vtype].length) - xf, vf, vl


def outside(ar: Arith, u: Vehicle, lane: str) -> VehiclePlan:
    """A vehicle the plan leaves out, as the constant model predicts it: its lane, its speed."""
    return VehiclePlan(u.id, u.vtype, lane, Trajectory.constant(ar, u.x, u.v))


def traffic_pair(ar: Arith, P: Params, plan: Plan, lv: VehiclePlan, fv: VehiclePlan, lane: str,
                 H: Num | None, vp: VehiclePlan, until: Num | None = None,
                 committed: bool = False) -> Iterator[tuple[str, Bool]]:
    """``fv`` behind ``lv`` in ``lane``, one of them the planned ``vp`` and the other outside
    the plan: until the hand-over H only (traffic outside the plan is IDM's afterwards),
    the gap (constant model) and the follower's Room_ρ (braking model; an unplanned
    follower's own, the responsible driver of SPEC §7), and at H the pair recoverable
    (the domain's initial condition) if ``vp`` is still in the lane then.
    ``committed``: the other one follows its own plan (``state.Committed``) until
    ``until``; the pair is checked along it until the earlier of H and ``until``, and
    is recoverable then if both still share the lane.  Lazily, cheapest first: a concrete
    caller that stops at the first failure builds nothing after it."""
    if until is not None:
        H = until if H is None else ar.min(H, until)
    pair = f"{lane}:{fv.id}->{lv.id}"
    yield f"gap:{pair}", pair_holds(ar, P, plan, lv, fv, lane, H, committed=committed)
    yield f"room:{pair}", pair_holds(ar, P, plan, lv, fv, lane, H, room=True, committed=committed)
    if H is not None and stays(vp, lane):
        ok = handover(ar, P, lv, fv, H)
        if committed:
            other = fv if vp is lv else lv
            o = lane_occupancy(ar, P, other, lane)
            there = ar.le(o[0], H) if o[1] is None else ar.and_(ar.le(o[0], H), ar.lt(H, o[1]))
            ok = ar.or_(ar.not_(there), ok)
        yield f"handover:{pair}", ok


def traffic_conditions(ar: Arith, P: Params, plan: Plan, state: MergeState) -> Iterator[tuple[str, Bool]]:
    """The plan against the whole state: every planned vehicle against every vehicle the
    plan leaves out that shares a lane with it (``traffic_pair``), ahead or behind —
    whichever is ahead at the start of their common interval, the gap check includes
    that instant, so one of the two orders must hold throughout.  A vehicle on another
    decision (``state.committed``) is taken along its own trajectory and lanes, until
    its plan releases it: the same pair check, so composition rests on the same lemma.
    A plan that includes a vehicle no plan may include (``state.untouchable``) fails.
    Lazily, as ``traffic_pair``."""
    planned = set(plan.ids)
    for v in sorted(planned & state.untouchable):
        yield f"fixed:{v}", False
    H = horizon(ar, P, plan)
    known = {c.plan.id: c for c in state.committed}
    lanes = {"outer": state.outer, "inner": state.inner}
    for vp in plan.vehicles:
        for lane in LANES:
            if occupancy(ar, P, plan, vp.id, lane) is None:
                continue
            others = [(outside(ar, u, lane), None, False) for u in lanes.get(lane, ())
                      if u.id not in planned and u.id not in known]
            others += [(c.plan, c.until, True) for c in state.committed
                       if c.plan.id not in planned and lane_occupancy(ar, P, c.plan, lane) is not None]
            for up, until, cm in others:
                name = f"traffic:{lane}:{vp.id}~{up.id}"
                if len(up.traj.segments) > MAX_SEGMENTS:  # beyond what the pair lemma covers
                    yield name, False
                    continue
                yield name, ar.any_of(ar.all_of(c for _, c in traffic_pair(ar, P, plan, lv, fv, lane, H, vp,
                                                                            until, cm))
                                      for lv, fv in ((up, vp), (vp, up)))


def plan_ok(ar: Arith, P: Params, plan: Plan) -> Bool:
    return ar.and_(*[c for _, c in conditions(ar, P, plan)])


def failing(ar: Arith, P: Params, plan: Plan) -> list[str]:
    """Names of the conditions a concrete plan breaks (diagnostics)."""
    return [name for name, c in conditions(ar, P, plan) if not c]


def first_failing(ar: Arith, P: Params, plan: Plan) -> str | None:
    """The first of them, or None; builds nothing after it (``conditions`` is lazy)."""
    return next((name for name, c in conditions(ar, P, plan) if not c), None)
