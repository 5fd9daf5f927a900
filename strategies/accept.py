"""``gap.accept`` (SPEC §2, ``reference`` only; DEVIATIONS Ref-16): R merges into a gap
of the outer lane that already meets every obligation, nobody else's plan changes.

Trusted core, over the arithmetic interface like ``cases``.  R keeps its nominal run of
§3.2.1 (Eq (19): v_0 to the start of the acceleration lane, t_r^normal) — or, slower
than v_ramp upstream with the room to reach it, first speeds up to v_ramp and cruises
there to the lane start (``approach``, Ref-18) — and then moves at a constant rate to a
target speed v* (Eq (13), (14) with the gap's leader l in the role of the matched
vehicle):

    v* = min(v_max − ε, max(v_min, v_l − ε))  (a leader l),   v* = v_max − ε  (no leader),

ε = ``speed_order`` (Ref-13);

with a = +A_R when v_0 ≤ v* and a = −A_R otherwise (the type's acceleration as a
comfortable rate), from t_s until t_r = t_s + |v* − v_0| / A_R, held after.  R merges
with its whole body on the acceleration lane (x_merge ≥ L_R) at a speed Eq (15) admits:

* v_0 ≥ v_min: R keeps v_0 until x = L_R, t_s = t_r^normal + max(0, L_R − x_0⁺) / v_0,
  or later until it is S_safe + plan_margin clear of a slower follower still level with
  it, and merges then, v_merge = v_0;
* v_0 < v_min (t_s = t_r^normal): on reaching v_min (Eq (13), (14)) if x ≥ L_R by then,
  else at t_r if x ≥ L_R by then, else on reaching L_R at v* — each in closed form;
* v_min out of reach (``safety.floor_waived``, Ref-17: R slowed or stopped far down the
  lane, e.g. by the shield): it merges at the highest speed from which it could still
  stop before L_b after a refused entry (Eq (14) solved for v), below v_min;
* ``match`` (the gap's second try, ``state.gaps``): t_s = t_r^normal, and R merges at
  v_merge = v* — at t_r if x ≥ L_R by then, else on reaching L_R; or, where v* is past
  the lane end's reach (Ref-19: a truck needs 141 m to go from v_min to 26.5 m/s), on
  reaching the highest speed it can still stop from before L_b (``top_speed``), moving
  on to v* after.  Merging near the leader's speed needs a far smaller gap than merging
  at v_min into faster traffic: the follower's Room_ρ falls with v_f² − v_merge².

The gap is accepted only if reference's checks hold against both neighbours exactly as
against any other vehicle outside a plan (``safety.traffic_pair``: the gap at the check
spacing and Room_ρ of the follower until the hand-over, then recoverable), with l
ahead of R and R ahead of the follower f; then the plan check of every plan
(``safety.conditions``: actuation, speeds, Eq (15), the lane end) and, in ``plan``, the
checks against the rest of the state.
"""

from __future__ import annotations

import functools
from fractions import Fraction

from .arith import Num
from .cases import Ctx, planned
from .kinematics import Trajectory
from .params import Params
from .plan import Plan
from .safety import PLAN_CHECK, floor_waived, gap_at, horizon, outside, traffic_pair
from .state import Neighbourhood, Vehicle, t_normal


def accept(x: Ctx, nb: Neighbourhood) -> Plan:
    """The gap.accept plan for R between ``nb.pm1`` (leader l) and ``nb.pp1`` (follower f);
    raises ``cases.Infeasible`` if one of the checks fails."""
    x.path.append("gap.accept")
    ar, P, R0, lead, follow = x.ar, x.P, nb.R, nb.pm1, nb.pp1
    zero, v_min, a_R = x.c(0), x.c(P.v_min), x.accel(R0)
    # From here on R is R at t_n, after its approach if it makes one.
    R, t_n, pre, x_start = approach(x, R0)
    # Ref-13: below v_max and the leader's speed by ``speed_order``, so that no float
    # rounding puts R's planned speed above v_max or decides its tail behind l.
    tie = x.c(P.speed_order)
    cap = x.c(P.v_max) - tie
    v_star = cap if lead is None else ar.min(cap, ar.max(v_min, lead.v - tie))
    # x_merge in closed form (Eq (14)) from the start of the lane, not read off the
    # trajectory: R merging on reaching L_R is at x = L_R exactly over floats too.
    # SUMO changes lanes only from the acceleration lane itself: a merge planned at x = 0
    # was made at the lane end in a replay.  R's whole body must be on it.
    L = x.length(R)
    if nb.match:
        # From the lane start R moves to v* (Eq (13), (14)), then merges: at t_r if its
        # body is on the lane by then, else on reaching L_R at v*.
        t_s, v_m = t_n, v_star
        if ar.decide(ar.le(R.v, v_star), "accept.speed_up"):
            a, t_r = a_R, t_n + ar.div(v_star - R.v, a_R, "(13)")
        else:
            a, t_r = -a_R, t_n + ar.div(R.v - v_star, a_R, "(13)")
        x_r = x_start + ar.div(v_star * v_star - R.v * R.v, 2 * a, "(14)")
        v_top = top_speed(x, R, x_start)
        if ar.decide(ar.and_(ar.lt(R.v, v_top), ar.lt(v_top, v_star)), "accept.capped"):
            # Ref-19: v* lies beyond the lane end's reach; R merges on reaching the
            # highest speed that still leaves it the room to stop, and moves on to v*.
            t_m, v_m = t_n + ar.div(v_top - R.v, a_R, "(13)"), v_top
            x_m = x_start + ar.div(v_top * v_top - R.v * R.v, 2 * a_R, "(14)")
        elif ar.decide(ar.le(L, x_r), "accept.on_at_vstar"):
            t_m, x_m = t_r, x_r
        else:
            t_m, x_m = t_r + ar.div(L - x_r, v_star, "accept"), L
    elif ar.decide(ar.le(v_min, R.v), "accept.fast_enough"):
        # Eq (15) holds at once: R keeps v_0 until its body is on the lane, merges, then
        # moves to v*.
        if ar.decide(ar.lt(x_start, L), "accept.body_on"):
            t_s, x_m = t_n + ar.div(L - x_start, R.v, "accept"), L
        else:
            t_s, x_m = t_n, x_start
        if follow is not None and ar.decide(ar.lt(follow.v, R.v), "accept.overtakes"):
            # A slower follower f still level with R (a truck at rest by the lane, say): R
            # keeps v_0 until its tail is S_safe + plan_margin ahead of f at f's speed,
            # x_0 + v_0 (t − t_n) − L_R − (x_f + v_f t) = S, and merges then if that is later.
            need = x.c(P.S_safe + P.plan_margin) + L + follow.x - x_start + R.v * t_n
            t_p = ar.div(need, R.v - follow.v, "accept")
            if ar.decide(ar.lt(t_s, t_p), "accept.pass_first"):
                t_s, x_m = t_p, x_start + R.v * (t_p - t_n)
        t_m, v_m = t_s, R.v
        if ar.decide(ar.le(R.v, v_star), "accept.speed_up"):
            a, t_r = a_R, t_s + ar.div(v_star - R.v, a_R, "(13)")
        else:
            a, t_r = -a_R, t_s + ar.div(R.v - v_star, a_R, "(13)")
    else:
        # v_0 < v_min <= v*: from the lane start R speeds up to v*; it merges on reaching
        # v_min (Eq (13), (14)) if its body is on the lane by then, else at the first
        # breakpoint where it is (t_r), else on reaching L_R at v* (no square root).
        t_s, a, t_r = t_n, a_R, t_n + ar.div(v_star - R.v, a_R, "(13)")
        x_v = x_start + ar.div(v_min * v_min - R.v * R.v, 2 * a_R, "(14)")
        x_r = x_start + ar.div(v_star * v_star - R.v * R.v, 2 * a_R, "(14)")
        if ar.decide(floor_waived(ar, P, R.vtype, R.x, R.v), "accept.restart"):
            # Ref-17: v_min is out of reach; R merges at the highest speed from which it
            # can still stop before L_b after a refused entry (``top_speed``).
            v_m = top_speed(x, R, x_start)
            x.require(ar.lt(R.v, v_m), "R speeds up to its merge")
            t_m = t_n + ar.div(v_m - R.v, a_R, "(13)")
            x_m = x_start + ar.div(v_m * v_m - R.v * R.v, 2 * a_R, "(14)")
        elif ar.decide(ar.le(L, x_v), "accept.on_at_vmin"):
            t_m, v_m, x_m = t_n + ar.div(v_min - R.v, a_R, "(13)"), v_min, x_v
        elif ar.decide(ar.le(L, x_r), "accept.on_at_vstar"):
            t_m, v_m, x_m = t_r, v_star, x_r
        else:
            t_m, v_m, x_m = t_r + ar.div(L - x_r, v_star, "accept"), v_star, L
    x.require(ar.le(L, x_m), "R's body on the acceleration lane at the merge")
    traj = Trajectory(R0.x, R0.v, (*pre, (t_s, a), (t_r, zero)))
    plan = Plan(x.controller, tuple(x.path), True, (planned(R0, "ramp", traj, t_m, "outer"),),
                merge_time=t_m, merge_x=x_m, order={"ramp": (R0.id,), "outer": (R0.id,)}, v_merge=v_m)
    vp, H = plan.vehicles[0], horizon(ar, P, plan)
    lv = None if lead is None else outside(ar, lead, "outer")
    fv = None if follow is None else outside(ar, follow, "outer")
    pairs = [(a, b) for a, b in ((lv, vp), (vp, fv)) if a is not None and b is not None]
    # A necessary part of the pair checks, in a few operations: both gaps at S_safe at
    # t_merge (the checks ask S_safe + plan_margin / 2 on an interval that starts there),
    # so the gaps out of R's reach are refused before any closed form is built.
    for ahead, behind in pairs:
        x.require(ar.le(x.c(P.S_safe), gap_at(ar, P, ahead, behind, t_m)[0]), "gaps at the merge")
    for ahead, behind in pairs:
        for name, cond in traffic_pair(ar, P, plan, ahead, behind, "outer", H, vp):
            x.require(cond, PLAN_CHECK + name)
    return plan


def top_speed(x: Ctx, R: Vehicle, x_start: Num) -> Num:
    """The highest speed v R can merge at, speeding up at A_R from v_0 at ``x_start``,
    and still stop before L_b (less ``plan_margin``) after a refused entry (Ref-14):
    x_start + (v² − v_0²)/2A_R + v ρ + v²/2b_R = L_b − margin, Eq (14) solved for v.
    Raises ``cases.Infeasible`` if R has no such room at all."""
    ar, P = x.ar, x.P
    a_R = x.accel(R)
    rho, b_R = x.c(P.step), x.c(P.types[R.vtype].decel)
    c2 = ar.div(x.c(1), 2 * a_R, "accept") + ar.div(x.c(1), 2 * b_R, "accept")
    D = x.c(P.L_b - P.plan_margin) - x_start + ar.div(R.v * R.v, 2 * a_R, "(14)")
    x.require(ar.lt(x.c(0), D), "room to merge before L_b")
    return ar.div(ar.sqrt(rho * rho + 4 * c2 * D, "accept") - rho, 2 * c2, "accept")


def approach(x: Ctx, R: Vehicle) -> tuple[Vehicle, Num, tuple[tuple[Num, Num], ...], Num]:
    """Ref-18: R upstream (x_0 < 0) slower than v_ramp speeds up at A_R from t = 0.  With
    the room, (v_ramp² − v_0²)/2A_R ≤ −x_0 (Eq (14)), it cruises at v_ramp to the lane
    start and arrives at t_n = (v_ramp − v_0)/A_R + (−x_0 − (v_ramp² − v_0²)/2A_R)/v_ramp
    (Eq (13), (19)); else it is still below v_ramp there, and its run to v* simply starts
    at t = 0 from x_0 (t_n = 0, no breakpoint at the lane start, no square root).
    Otherwise its nominal run of Eq (19) stands: v_0 to the lane start, t_n = t_r^normal
    (defined: R is on the lane or at v_0 ≥ v_ramp > 0, Ref-15).  Keeping a crawling v_0
    to the lane, as Eq (19) has it, put the merge of an R at 1 m/s 239 m upstream at
    t = 249 s.

    Returns R as it is at t_n, t_n, the trajectory's segments up to t_n (each (start
    time, acceleration)), held after, and where R's run from t_n starts (x_start)."""
    ar, zero = x.ar, x.c(0)
    v_r, a_R = x.c(x.P.v_ramp), x.accel(R)
    hold = ((zero, zero),)
    if ar.decide(ar.lt(R.x, zero), "accept.upstream") and ar.decide(ar.lt(R.v, v_r), "accept.slow"):
        if ar.decide(ar.le(v_r * v_r - R.v * R.v, -2 * a_R * R.x), "accept.approach"):
            t_1 = ar.div(v_r - R.v, a_R, "(13)")
            t_e = t_1 + ar.div(-R.x - ar.div(v_r * v_r - R.v * R.v, 2 * a_R, "(14)"), v_r, "(19)")
            return Vehicle(R.id, R.vtype, R.lane, zero, v_r), t_e, ((zero, a_R), (t_1, zero)), zero
        return R, zero, hold, R.x
    return R, t_normal(ar, R), hold, ar.max(R.x, zero)


@functools.lru_cache(maxsize=256)
def wait_at(P: Params, vtype: str) -> Fraction:
    """Where ``fallback`` lets R of this type come to rest: its tail ``P.fallback_stop``
    into the acceleration lane (CAV 10 m, CAT 12 m with the defaults), so that from rest
    it has nearly the whole lane to speed up before it merges (the ``match`` try's
    ``top_speed``: a CAV 24.5 m/s, a CAT 20.1 m/s).  Ref-19: resting at the last point
    from which it could still reach v_min (CAV 101.9 m, CAT 61.0 m), as before, left it
    merging at v_min in front of 26.5 m/s traffic: a CAT resting at 61.0 m was refused
    aligned gaps of 86–93 m (1000/500, seed 0), and the ramp queued behind it."""
    return P.types[vtype].length + P.fallback_stop
