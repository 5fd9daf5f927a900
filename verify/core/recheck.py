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

from strategies.arith import ExactArith, Undecided, Undefined
from strategies.cases import Ctx, Infeasible, plan_for
from strategies.controllers import decide_or_fallback, plan
from strategies.kinematics import min_gap
from strategies.params import Params
from strategies.plan import Plan
from strategies.safety import conditions
from strategies.state import MergeState, Neighbourhood, candidates

from .domain import Domain, Shape
from .domain import neighbourhood as domain_neighbourhood
from .obligations import Check, checks, everyone, gap, physical


@dataclass(frozen=True)
class Verdict:
    confirmed: bool
    margin: float | None = None  # for gap checks: S_safe − the smallest gap (> 0: violated)
    note: str = ""


def neighbourhood(shape: Shape, values: dict[str, Fraction], ar: ExactArith) -> Neighbourhood:
    return domain_neighbourhood(shape, lambda n: ar.num(values[f"{n}.x"]), lambda n: ar.num(values[f"{n}.v"]))


def violation(controller: str, shape: Shape, values: dict[str, Fraction], dom: Domain, P: Params,
              path: tuple[str, ...], obligation: str, detail: str) -> Verdict:
    ar = ExactArith()
    try:
        nb = neighbourhood(shape, values, ar)
        if obligation == "defined":
            x = Ctx(ar, P, controller)
            try:
                plan = plan_for(x, nb)
                for name, cond in conditions(ar, P, plan):
                    x.require(cond, name)
            except Undefined as e:
                return Verdict(True, None, str(e))
            except Infeasible:
                pass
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
            if chk.obligation != obligation or chk.detail != detail:
                continue
            if chk.interval is None:
                return Verdict(not chk.holds(ar, None), None, "evaluated exactly")
            return _timed(ar, P, phys, nb, chk, values.get("t"))
        return Verdict(False, note="the obligation does not apply to the exact plan")
    except Undecided as e:
        return Verdict(False, note=f"exact evaluation undecided: {e}")


def _timed(ar: ExactArith, P: Params, phys: Plan, nb: Neighbourhood, chk: Check, t_hint: Fraction | None
           ) -> Verdict:
    """Look for a violating instant exactly: the solver's own t, and for either order of
    the pair the closed-form worst instant of its gap on the interval."""
    lo, hi = chk.interval  # type: ignore[misc]
    if not ar.lt(lo, hi):
        return Verdict(False, note="the pair never shares the lane")
    vs = {v.id: v for v in everyone(ar, phys, nb)[0]}
    a, b = (vs[i] for i in chk.pair)  # type: ignore[union-attr]
    ts = [lo]
    if t_hint is not None and ar.le(lo, ar.num(t_hint)) and ar.lt(ar.num(t_hint), hi):
        ts.append(ar.num(t_hint))
    for lead, follow in ((a, b), (b, a)):
        L = ar.num(P.types[lead.vtype].length)
        ts.append(min_gap(ar, lead.traj, follow.traj, L, lo, hi)[1])
    for t in ts:
        if not chk.holds(ar, t):
            worst = max(float(gap(ar, P, a, b, t)), float(gap(ar, P, b, a, t)))
            return Verdict(True, float(P.S_safe) - worst, f"gap {worst:.4f} m at t = {float(t):.3f} s")
    return Verdict(False, note="no violating instant found exactly")


def takes_path(controller: str, shape: Shape, values: dict[str, Fraction], P: Params,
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


def selected(shape: Shape, values: dict[str, Fraction], P: Params) -> bool:
    """Does §3.2.1 hand this state to the shape's p?  Only then do ``plan`` and a replay
    in SUMO take the path the decision for p takes.  The offsets are exact; the order is
    ``candidates``' own (which, as in a replay, compares them as floats)."""
    ar = ExactArith()
    try:
        return candidates(ar, P, _state(neighbourhood(shape, values, ar)))[0].id == "p"
    except (Undecided, Undefined):
        return False


def plan_takes(controller: str, shape: Shape, values: dict[str, Fraction], P: Params,
               path: tuple[str, ...]) -> bool:
    """Does ``plan`` — the whole decision, as a replay runs it — take ``path`` here, exactly?"""
    ar = ExactArith()
    try:
        return plan(_state(neighbourhood(shape, values, ar)), controller, P, ar).path == path
    except (Undecided, Undefined):
        return False
