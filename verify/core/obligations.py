"""The proof obligations of SPEC §3 as predicates over a plan (trusted core).

Each obligation instance is a ``Check`` whose ``holds`` is a boolean of the
arithmetic, built branch-free (positions at a time t are nested ``ite`` over the
trajectory's pieces).  The same predicate is

* negated and handed to z3 over the symbolic plan (a model is a candidate violation),
* evaluated exactly over the physical plan of a concrete state (the re-check).

``gap.continuous`` is a ``Check`` with a free time: z3 gets a fresh t in the
interval (∃t refuted, quantifier-free); the exact re-check evaluates it at the
closed-form worst instant of the interval.

Each ``gap.*`` obligation is stated in both traffic models of SPEC §7 (``Check.traffic``):

* ``constant`` — the gap itself is ≥ S_safe, traffic outside the plan at its speed;
* ``braking`` — the follower of the pair has Room_ρ (``strategies.shield.room_ok``: gap ≥
  S_safe + [D_ρ(v_f, v_l; A_f)]₊) along the predicted motion, at the merge instant and the
  lane-change instant for ``gap.merge`` / ``gap.lane_change``, at every t for
  ``gap.continuous``.  Room_ρ keeps the runtime shield silent (it implies Safe_ρ for every
  command up to A_f), and from Safe_ρ the ``shield`` proof keeps ≥ S_safe whatever the
  leader does within its bounds.  A planned follower is shielded; an unplanned follower
  behind a planned vehicle is given the room a responsible driver (SPEC §7: one that
  brakes at its decel when its own Safe_ρ fails) needs — no plan can stop a follower
  that accelerates into it.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from mergeproof.strategies.arith import Arith, Bool, Num, memoised
from mergeproof.strategies.kinematics import Trajectory
from mergeproof.strategies.params import Params
from mergeproof.strategies.plan import Plan, VehiclePlan
from mergeproof.strategies.shield import room_ok
from mergeproof.strategies.state import Neighbourhood

OBLIGATIONS = ("gap.merge", "gap.lane_change", "gap.continuous", "actuation", "speed", "lane.end",
               "defined", "coverage", "vacuity", "shield", "merge.proved")
#: SPEC §7 traffic models; every status names its model.
TRAFFIC = ("constant", "braking")


@dataclass(frozen=True)
class Check:
    """One instance of an obligation on one plan.

    ``holds(ar, t)``: t is None for untimed checks; for timed ones (``interval`` set)
    it must hold for every t in [lo, hi) (hi None: unbounded).
    """

    obligation: str
    detail: str
    holds: Callable[[Arith, Num | None], Bool]
    interval: tuple[Num, Num | None] | None = None
    pair: tuple[str, str] | None = None  # (leader, follower) of a gap check
    traffic: str = "constant"  # the SPEC §7 model the instance is stated in
    closed: bool = False  # the interval includes hi (an instant: lo = hi)


def _at(ar: Arith, traj: Trajectory, t: Num, speed: bool) -> Num:
    """Position (or speed) at t as nested ``ite`` over the pieces: branch-free."""
    return ar.cached(("at", traj, t, speed), lambda: _build_at(ar, traj, t, speed))


def _build_at(ar: Arith, traj: Trajectory, t: Num, speed: bool) -> Num:
    ps = traj.pieces(ar)
    out = ps[-1].speed(ar, t) if speed else ps[-1].position(ar, t)
    for p in reversed(ps[:-1]):
        out = ar.ite(ar.lt(t, p.t1), p.speed(ar, t) if speed else p.position(ar, t), out)
    return out


def position_at(ar: Arith, traj: Trajectory, t: Num) -> Num:
    return _at(ar, traj, t, False)


def speed_at(ar: Arith, traj: Trajectory, t: Num) -> Num:
    return _at(ar, traj, t, True)


def occupancy(ar: Arith, vp: VehiclePlan, lane: str) -> tuple[Num, Num | None] | None:
    """[enter, leave) of a vehicle in ``lane`` at the planned instants (no replay slack)."""
    if vp.lane == lane:
        return (ar.num(0), vp.lane_change)
    if vp.to_lane == lane:
        return (vp.lane_change, None)
    return None


def in_lane(ar: Arith, occ: tuple[Num, Num | None], t: Num) -> Bool:
    return ar.and_(ar.le(occ[0], t), ar.lt(t, occ[1])) if occ[1] is not None else ar.le(occ[0], t)


@memoised
def gap(ar: Arith, P: Params, lead: VehiclePlan, follow: VehiclePlan, t: Num) -> Num:
    """x_l(t) − L_l − x_f(t) (SPEC §1)."""
    length = ar.num(P.types[lead.vtype].length)
    return position_at(ar, lead.traj, t) - length - position_at(ar, follow.traj, t)


@memoised
def apart(ar: Arith, P: Params, a: VehiclePlan, b: VehiclePlan, t: Num) -> Bool:
    """a and b keep S_safe in one lane at t, whichever is ahead.  The two gaps sum to
    −(L_a + L_b) < 0, so by continuity two vehicles that stay apart never swap order:
    the obligation does not take the controller's word for the order in a lane."""
    # As 0 ≤ g − S_safe, the very conjunct of ``room`` (``strategies.shield.room_ok``),
    # so that ``rules.instantiated`` sees Room_ρ ⇒ apart by its structure.
    S, zero = ar.num(P.S_safe), ar.num(0)
    return ar.or_(ar.le(zero, gap(ar, P, a, b, t) - S), ar.le(zero, gap(ar, P, b, a, t) - S))


@memoised
def room(ar: Arith, P: Params, lead: VehiclePlan, follow: VehiclePlan, t: Num) -> Bool:
    """Room_ρ(A_f) of ``follow`` behind ``lead`` at t (``strategies.shield.room_ok``): the
    shield would let it hold any command up to its maximum acceleration for the next
    step, and from there keeps S_safe whatever the leader does within its bounds."""
    return room_ok(ar, P, follow.vtype, lead.vtype, gap(ar, P, lead, follow, t), speed_at(ar, follow.traj, t),
                   speed_at(ar, lead.traj, t))


@memoised
def roomy(ar: Arith, P: Params, a: VehiclePlan, b: VehiclePlan, t: Num) -> Bool:
    """``room`` in one lane at t, whichever of a and b is behind (as ``apart``)."""
    return ar.or_(room(ar, P, a, b, t), room(ar, P, b, a, t))


def everyone(ar: Arith, plan: Plan, nb: Neighbourhood) -> tuple[list[VehiclePlan], set[str]]:
    """Every vehicle of the neighbourhood: planned ones as planned, the others at their
    original speed in their lane.  Returns them and the ids the plan controls."""
    planned = {v.id for v in plan.vehicles}
    out = list(plan.vehicles)
    for v in (nb.R, nb.p, nb.pm1, nb.pp1, nb.q, nb.qp1):
        if v is not None and v.id not in planned:
            out.append(VehiclePlan(v.id, v.vtype, v.lane, Trajectory.constant(ar, v.x, v.v)))
    return out, planned


def out_of_reach(ar: Arith, P: Params, R: VehiclePlan) -> Bool:
    """Where Eq (15)'s floor is waived (DEVIATIONS Ref-17), stated here on its own, not
    read from the controller: R starts slower than v_min, and even at full acceleration
    from where it is on the acceleration lane (or its start) it would reach v_min past
    the point from which it could still stop before L_b braking at its decel after one
    step at v_min."""
    t = P.types[R.vtype]
    v0, x0, v_min = R.traj.v0, R.traj.x0, ar.num(P.v_min)
    x_at_vmin = ar.max(x0, ar.num(0)) + (v_min * v_min - v0 * v0) * ar.num(1 / (2 * t.accel))
    stop = v_min * ar.num(P.step) + v_min * v_min * ar.num(1 / (2 * t.decel))
    return ar.and_(ar.lt(v0, v_min), ar.lt(ar.num(P.L_b), x_at_vmin + stop))


def checks(ar: Arith, P: Params, plan: Plan, nb: Neighbourhood, post_merge: Num) -> list[Check]:
    """Every obligation instance that applies to ``plan`` (SPEC §3), stated from the
    trajectories and lane changes alone — not from the plan's own merge point or order."""
    out: list[Check] = []
    zero, v_max = ar.num(0), ar.num(P.v_max)
    vehicles, planned = everyone(ar, plan, nb)
    by_id = {v.id: v for v in vehicles}

    for vp in plan.vehicles:
        vt = P.types[vp.vtype]
        lo, hi = ar.num(-vt.decel), ar.num(vt.accel)
        segs = vp.traj.segments
        out.append(Check("actuation", vp.id, lambda a, _t, segs=segs, lo=lo, hi=hi:
                         a.and_(*[a.and_(a.le(lo, acc), a.le(acc, hi)) for _, acc in segs])))
        traj = vp.traj
        out.append(Check("speed", vp.id, lambda a, _t, traj=traj:
                         a.and_(*[a.and_(a.le(zero, pc.v), a.le(pc.v, v_max)) for pc in traj.pieces(a)])))
    R = by_id[nb.R.id]
    t_m = R.lane_change if R.to_lane == "outer" else None
    if t_m is not None:
        x_m, v_m = position_at(ar, R.traj, t_m), speed_at(ar, R.traj, t_m)
        waived = out_of_reach(ar, P, R)
        # Eq (15), its floor waived where v_min is out of R's reach (Ref-17).
        out.append(Check("speed", "v_merge in [v_min, v_max] (Eq 15)", lambda a, _t:
                         a.and_(a.or_(a.le(a.num(P.v_min), v_m), waived), a.le(v_m, v_max))))
        out.append(Check("lane.end", "0 <= x_merge <= L_b", lambda a, _t:
                         a.and_(a.le(zero, x_m), a.le(x_m, a.num(P.L_b)))))
    else:
        rest = R.traj.pieces(ar)[-1]  # R must come to rest on the acceleration lane
        # ... read off its last piece, which is where it ends only if its breakpoints come
        # in time order (a fallback braking "before t = 0" rested at wait_at from x = 150 m).
        segs = R.traj.segments
        out.append(Check("lane.end", f"{R.id} rests before L_b", lambda a, _t, rest=rest, segs=segs: a.and_(
            a.le(rest.v, zero), a.le(zero, rest.v), a.le(rest.a, zero), a.le(zero, rest.a),
            a.le(rest.x, a.num(P.L_b)),
            *[a.le(t0, t1) for (t0, _), (t1, _) in zip(segs, segs[1:], strict=False)])))
    for mover, lane, what in ((R, "outer", "gap.merge"),) + tuple(
            (v, "inner", "gap.lane_change") for v in plan.vehicles if v.to_lane == "inner"):
        if mover.to_lane != lane:
            continue
        tc = mover.lane_change
        for other in vehicles:
            occ = occupancy(ar, other, lane) if other.id != mover.id else None
            if occ is None:
                continue
            out.append(Check(what, f"{mover.id}~{other.id}",
                             lambda a, _t, occ=occ, m=mover, o=other, tc=tc:
                             a.or_(a.not_(in_lane(a, occ, tc)), apart(a, P, m, o, tc)),
                             pair=(mover.id, other.id)))
            # braking: the entering pair has Room_ρ at the instant of entry (an instant
            # check, so that the closed form of the plan check can discharge it).
            out.append(Check(what, f"{lane}:{mover.id}~{other.id}",
                             lambda a, t, occ=occ, m=mover, o=other:
                             a.or_(a.not_(in_lane(a, occ, t)), roomy(a, P, m, o, t)),
                             interval=(tc, tc), pair=(mover.id, other.id), traffic="braking", closed=True))
    H = (t_m + post_merge) if t_m is not None else post_merge
    for i, va in enumerate(vehicles):
        for vb in vehicles[i + 1:]:
            if va.id not in planned and vb.id not in planned:
                continue  # traffic the controller does not touch
            for lane in ("ramp", "outer", "inner"):
                oa, ob = occupancy(ar, va, lane), occupancy(ar, vb, lane)
                if oa is None or ob is None:
                    continue
                lo = ar.max(oa[0], ob[0])
                # Two planned vehicles: for every t, as reference checks them (``safety.conditions``)
                # — stronger than the post-merge horizon, and no min with t_merge + post_merge
                # for nlsat to split on.  Traffic outside the plan: until the hand-over.
                hi = None if va.id in planned and vb.id in planned else H
                for e in (oa[1], ob[1]):
                    if e is not None:
                        hi = e if hi is None else ar.min(hi, e)
                out.append(Check("gap.continuous", f"{lane}:{va.id}~{vb.id}",
                                 lambda a, t, va=va, vb=vb: apart(a, P, va, vb, t),
                                 interval=(lo, hi), pair=(va.id, vb.id)))
                out.append(Check("gap.continuous", f"{lane}:{va.id}~{vb.id}",
                                 lambda a, t, va=va, vb=vb: roomy(a, P, va, vb, t),
                                 interval=(lo, hi), pair=(va.id, vb.id), traffic="braking"))
    return out


def physical(ar: Arith, P: Params, plan: Plan) -> Plan:
    """The plan as vehicles can execute it: speeds saturate at 0 and v_max."""
    from dataclasses import replace

    vmax = ar.num(P.v_max)
    return replace(plan, vehicles=tuple(replace(v, traj=v.traj.clamped(ar, vmax)) for v in plan.vehicles))
