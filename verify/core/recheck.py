"""Exact re-check of a candidate violation through the controller's own code (trusted core).

A z3 model is only a candidate: here the state is rebuilt from the rounded decimal
values a scenario file carries, the controller runs over exact rationals
(``ExactArith``), the decision path must be the one z3 explored, and the obligation is
evaluated on the physical plan (speeds saturating at 0 and v_max).  Only a violation
found this way is a counterexample.
"""

from __future__ import annotations

from dataclasses import dataclass
from fractions import Fraction

from mergeproof.strategies.arith import ExactArith, Num, Undecided, Undefined
from mergeproof.strategies.controllers import Controller, decide, decide_or_fallback, plan
from mergeproof.strategies.kinematics import min_gap, windows
from mergeproof.strategies.params import Params
from mergeproof.strategies.plan import Plan, VehiclePlan
from mergeproof.strategies.shield import room_coeffs, room_distance
from mergeproof.strategies.state import MergeState, Neighbourhood, candidates

from .domain import Domain, Shape
from .domain import neighbourhood as domain_neighbourhood
from .obligations import Check, checks, everyone, gap, physical, speed_at


@dataclass(frozen=True)
class Verdict:
    confirmed: bool
    margin: float | None = None  # for gap checks: S_safe − the smallest gap (> 0: violated)
    note: str = ""


def neighbourhood(shape: Shape, values: dict[str, Fraction], ar: ExactArith) -> Neighbourhood:
    return domain_neighbourhood(shape, lambda n: ar.num(values[f"{n}.x"]), lambda n: ar.num(values[f"{n}.v"]))


def violation(controller: str | Controller, shape: Shape, values: dict[str, Fraction], dom: Domain, P: Params,
              path: tuple[str, ...], obligation: str, detail: str, traffic: str = "constant") -> Verdict:
    ar = ExactArith()
    try:
        nb = neighbourhood(shape, values, ar)
        if obligation == "defined":
            # The decision itself, not its fallback: an undefined formula makes the plan
            # with ``feasible`` False (``controllers.decide``), a failed check none.
            own = decide(ar, P, nb, controller)
            if own is not None and not own.feasible:
                return Verdict(True, None, own.note)
            return Verdict(False, note="every formula is defined at this state")
        plan = decide_or_fallback(ar, P, nb, controller)
        if plan.path != path:
            return Verdict(False, note=f"exact run takes path {list(plan.path)}, not {list(path)}")
        if not plan.vehicles:
            return Verdict(False, note=f"no plan: {plan.note}")
        # Commands (accelerations, speeds, the merge point) are judged as planned; gaps on
        # the motion vehicles can execute, speeds saturating at 0 and v_max.
        timed = obligation in ("gap.continuous", "gap.merge", "gap.lane_change")
        phys = physical(ar, P, plan) if timed else plan
        for chk in checks(ar, P, phys, nb, ar.num(dom.post_merge)):
            if chk.obligation != obligation or chk.detail != detail or chk.traffic != traffic:
                continue
            if chk.interval is None:
                return Verdict(not chk.holds(ar, None), None, "evaluated exactly")
            return _timed(ar, P, phys, nb, chk, values.get("t"))
        return Verdict(False, note="the obligation does not apply to the exact plan")
    except Undecided as e:
        return Verdict(False, note=f"exact evaluation undecided: {e}")


def _timed(ar: ExactArith, P: Params, phys: Plan, nb: Neighbourhood, chk: Check, t_hint: Fraction | None
           ) -> Verdict:
    """Look for a violating instant exactly (``failing_instant``) and report it."""
    lo, hi = chk.interval  # type: ignore[misc]
    if hi is not None and not (ar.le(lo, hi) if chk.closed else ar.lt(lo, hi)):
        return Verdict(False, note="the pair never shares the lane")
    t = failing_instant(ar, P, phys, nb, chk, t_hint)
    if t is None:
        return Verdict(False, note="no violating instant found exactly")
    vs = {v.id: v for v in everyone(ar, phys, nb)[0]}
    a, b = (vs[i] for i in chk.pair)  # type: ignore[union-attr]
    if chk.traffic == "braking":
        short = min(shortfall(ar, P, a, b, t), shortfall(ar, P, b, a, t))
        return Verdict(True, short, f"Room_rho short by {short:.4f} m at t = {float(t):.3f} s")
    worst = max(float(gap(ar, P, a, b, t)), float(gap(ar, P, b, a, t)))
    return Verdict(True, float(P.S_safe) - worst, f"gap {worst:.4f} m at t = {float(t):.3f} s")


#: How many halvings ``failing_instant`` makes from its last candidate towards an open end.
APPROACH = 40


def failing_instant(ar: ExactArith, P: Params, phys: Plan, nb: Neighbourhood, chk: Check,
                    t_hint: Fraction | None = None) -> Num | None:
    """The earliest instant of a timed check at which it fails exactly, or None, among the
    closed-form candidates: the interval's start, ``t_hint`` (the solver's own t), and for
    either order of the pair the worst instants — of the gap (constant model) or of the
    two quadratics of Room_ρ on every piece pair (braking model).  On an interval open at
    hi the worst instant may be hi itself, outside it: if the check fails at hi, instants
    approaching hi from the last candidate are tried too (the check is continuous in t, so
    one close enough fails as well) — without them a file without the model's t (a
    closing gap, the minimum at the horizon) had no violating instant."""
    lo, hi = chk.interval  # type: ignore[misc]
    if hi is not None and not (ar.le(lo, hi) if chk.closed else ar.lt(lo, hi)):
        return None
    vs = {v.id: v for v in everyone(ar, phys, nb)[0]}
    a, b = (vs[i] for i in chk.pair)  # type: ignore[union-attr]
    ts: list[Num] = [lo] + ([ar.num(t_hint)] if t_hint is not None else [])
    for lead, follow in ((a, b), (b, a)):
        L = ar.num(P.types[lead.vtype].length)
        if chk.traffic == "braking":
            ts += room_instants(ar, P, lead, follow, L, lo, hi)
        elif hi is not None:
            ts.append(min_gap(ar, lead.traj, follow.traj, L, lo, hi)[1])

    def inside(t: Num) -> bool:
        return ar.le(lo, t) and (hi is None or (ar.le(t, hi) if chk.closed else ar.lt(t, hi)))

    cands = sorted({t for t in ts if inside(t)}, key=lambda t: t.mid())
    for t in cands:
        if not chk.holds(ar, t):
            return t
    if hi is None or chk.closed or not cands or chk.holds(ar, hi):
        return None
    last = cands[-1]
    for k in range(1, APPROACH + 1):
        t = hi - (hi - last) * ar.num(Fraction(1, 2**k))
        if inside(t) and not chk.holds(ar, t):
            return t
    return None



def room_instants(ar: ExactArith, P: Params, lead: VehiclePlan, follow: VehiclePlan, L: Num, lo: Num,
                  hi: Num | None) -> list[Num]:
    """Where Room_ρ of ``follow`` is smallest on [lo, hi]: every piece pair's window ends and
    the vertices of its two quadratics (``shield.room_coeffs``) inside the window."""
    out: list[Num] = []
    zero = ar.num(0)
    for pl, pf, c0, c1, empty in windows(ar, lead.traj, follow.traj, lo, hi):
        if empty:
            continue
        out += [c0] + ([c1] if c1 is not None else [])
        for _c0, q1, q2 in room_coeffs(ar, P, pl, pf, L, c0, follow.vtype, lead.vtype):
            if ar.lt(zero, q2):
                tv = c0 + ar.div(-q1, 2 * q2, "vertex")
                if ar.le(c0, tv) and (c1 is None or ar.le(tv, c1)):
                    out.append(tv)
    return out


def shortfall(ar: ExactArith, P: Params, lead: VehiclePlan, follow: VehiclePlan, t: Num) -> float:
    """S_safe + [D_ρ]₊ − gap for ``follow`` behind ``lead`` at t (> 0: Room_ρ fails)."""
    g = gap(ar, P, lead, follow, t)
    v_f, v_l = speed_at(ar, follow.traj, t), speed_at(ar, lead.traj, t)
    d = room_distance(ar, P, follow.vtype, lead.vtype, v_f, v_l)
    return float(P.S_safe) + max(float(d), 0.0) - float(g)


def takes_path(controller: str | Controller, shape: Shape, values: dict[str, Fraction], P: Params,
               path: tuple[str, ...]) -> bool:
    """Does the exact run of the controller's code at this state take ``path``?"""
    ar = ExactArith()
    try:
        return decide_or_fallback(ar, P, neighbourhood(shape, values, ar), controller).path == path
    except (Undecided, Undefined):
        return False


def _state(nb: Neighbourhood) -> MergeState:
    return MergeState(R=nb.R, outer=tuple(v for v in (nb.pm1, nb.p, nb.pp1) if v is not None),
                      inner=tuple(v for v in (nb.q, nb.qp1) if v is not None))


def selected(shape: Shape, values: dict[str, Fraction], P: Params, controller: str | Controller = "reference",
             path: tuple[str, ...] = ("gap.accept",)) -> bool:
    """Does §3.2.1 hand this state to the shape's p (a gap: does ``plan`` take ``path``)?
    Only then do ``plan`` and a replay
    in SUMO take the path the decision for p takes.  The offsets are exact; the order is
    ``candidates``' own (which, as in a replay, compares them as floats)."""
    ar = ExactArith()
    try:
        if shape.p is None:  # a gap: plan() reaches gap.accept only when no candidate has a plan
            return plan(_state(neighbourhood(shape, values, ar)), controller, P, ar).path == path
        return candidates(ar, P, _state(neighbourhood(shape, values, ar)))[0].id == "p"
    except (Undecided, Undefined):
        return False


def plan_takes(controller: str | Controller, shape: Shape, values: dict[str, Fraction], P: Params,
               path: tuple[str, ...]) -> bool:
    """Does ``plan`` — the whole decision, as a replay runs it — take ``path`` here, exactly?"""
    ar = ExactArith()
    try:
        return plan(_state(neighbourhood(shape, values, ar)), controller, P, ar).path == path
    except (Undecided, Undefined):
        return False
