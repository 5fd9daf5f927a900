"""The controllers ``paper`` and ``reference`` over the one case logic of ``cases``, and
the decision of any controller of the interface (``strategies.interface``).

``decide`` is the decision for one cooperative vehicle p — the function the proofs
explore; ``plan`` runs it over the §3.2.1 candidates of a whole traffic state.  Every
function takes the controller as its spec string (``resolve``: a built-in id or
``package.module:attr``) or as a ``Controller``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace
from fractions import Fraction

from .accept import accept, wait_at
from .arith import FLOAT, Arith, Undefined
from .cases import Ctx, Infeasible, plan_for
from .interface import Controller, ControllerError, from_import_path
from .kinematics import Trajectory
from .params import DEFAULT, Params
from .plan import Plan, VehiclePlan
from .safety import PLAN_CHECK, conditions, traffic_conditions
from .state import MergeState, Neighbourhood, Vehicle, candidates, gaps, neighbourhood

#: A caller's extra test on a plan that passed every check (``plan``'s ``admit``).
Admit = Callable[[Plan, MergeState], bool]
__all__ = ["CONTROLLERS", "PAPER", "REFERENCE", "Admit", "Controller", "ControllerError", "PLAN_CHECK",
           "as_controller", "decide", "decide_or_fallback", "fallback", "plan", "resolve"]


def case_logic(ar: Arith, P: Params, nb: Neighbourhood, label: str, sound: bool) -> Plan | None:
    """The case logic of ``cases`` / ``accept`` for one neighbourhood, then (``sound``:
    reference) its plan check: None when a check of ``reference`` fails; ``paper`` always
    commits (an undefined formula gives a plan with ``feasible`` False and no vehicles)."""
    x = Ctx(ar, P, label, sound)
    try:
        plan = accept(x, nb) if nb.p is None else plan_for(x, nb)
        for name, cond in conditions(ar, P, plan):  # one guard each: proofs slice by name
            x.require(cond, PLAN_CHECK + name)
        return plan
    except Infeasible:
        return None
    except Undefined as e:
        return Plan(label, tuple(x.path), False, note=str(e), coop=None if nb.p is None else nb.p.id)


def _paper(ar: Arith, P: Params, nb: Neighbourhood) -> Plan | None:
    return case_logic(ar, P, nb, "paper", False)


def _reference(ar: Arith, P: Params, nb: Neighbourhood) -> Plan | None:
    return case_logic(ar, P, nb, "reference", True)


#: The printed equations: the §3.2.1 vehicle cooperates whatever follows, no checks.
PAPER = Controller("paper", _paper)
#: The equations made sound (``strategies/DEVIATIONS.md``), gap.accept, the whole-state
#: checks, proved exits to ``fallback``, the runtime shield.
REFERENCE = Controller("reference", _reference, gaps=True, checked=True, exits=True, shield=True)
BUILTIN = {c.name: c for c in (PAPER, REFERENCE)}
CONTROLLERS = tuple(BUILTIN)  # the built-in ids: "paper", "reference"


def resolve(spec: str) -> Controller:
    """The controller a spec names: a built-in id (``CONTROLLERS``) or
    ``package.module:attr`` (``interface.from_import_path``; ``ControllerError`` if not)."""
    found = BUILTIN.get(spec)
    return found if found is not None else from_import_path(spec)


def as_controller(controller: str | Controller) -> Controller:
    return controller if isinstance(controller, Controller) else resolve(controller)


def decide(ar: Arith, P: Params, nb: Neighbourhood, controller: str | Controller) -> Plan | None:
    """The plan for cooperative vehicle p (a neighbourhood without p: a gap of the outer
    lane, ``state.gap``), or None when the controller finds no feasible plan with it
    (``Infeasible`` raised means the same; ``Undefined``: a plan with ``feasible`` False)."""
    ctl = as_controller(controller)
    if nb.p is None and not ctl.gaps:
        raise ValueError(f"{ctl.name} does not decide gaps (gap.accept is reference's, SPEC §2)")
    if nb.p is not None and not ctl.cooperates:
        raise ValueError(f"{ctl.name} does not cooperate with a vehicle p")
    try:
        result = ctl.decide(ar, P, nb)
    except Infeasible:
        return None
    except Undefined as e:
        return Plan(ctl.name, (), False, note=str(e), coop=None if nb.p is None else nb.p.id)
    if result is not None and result.controller != ctl.name:
        result = replace(result, controller=ctl.name)
    return result


def fallback(ar: Arith, P: Params, R: Vehicle, controller: str = "reference") -> Plan:
    """``fallback``: R never forces its way in.  It drives on to rest at the start of the
    acceleration lane (x_stop = ``accept.wait_at``), at the comfortable rate
    b = ``P.fallback_decel``: slower than v_top it speeds up at b to v_top and cruises
    (a queue that stopped it upstream lets it roll on), else it keeps its speed; then it
    brakes at b so as to rest at x_stop (harder, up to its maximum, if it is already too
    close).  Past x_stop it brakes at b, or harder if it must, to rest before
    L_b − ``P.fallback_stop``.  It is re-planned later: the replay and the experiment ask
    again every second.

    With d = x_stop − x_R and X = b d + v_0²/2 (speeding up from v_0 and braking at b
    meet at v_p² = X, Eq (14) both ways), v_top = min(v_ramp, X / v_ramp): then
    v_top² ≤ X, so R has room to speed up and brake, without a square root."""
    zero = ar.num(0)
    x_stop = ar.num(wait_at(P, R.vtype))
    b, c = ar.num(P.fallback_decel), ar.num(1 / (2 * P.fallback_decel))
    room = x_stop - R.x
    if ar.decide(ar.le(R.v * R.v * c, room), "fallback.room"):
        v_c = ar.num(P.v_ramp)
        v_top = ar.min(v_c, ar.div(b * room + R.v * R.v * ar.num(Fraction(1, 2)), v_c, "fallback"))
        if ar.decide(ar.le(v_top, R.v), "fallback.keep"):  # keep its speed, then brake
            if ar.decide(ar.lt(zero, R.v), "fallback.moving"):
                t_b = ar.div(room - R.v * R.v * c, R.v, "fallback")
                segs = ((zero, zero), (t_b, -b), (t_b + ar.div(R.v, b, "fallback"), zero))
            else:  # v_top = 0: at rest at x_stop already
                segs = ((zero, zero),)
        else:  # speed up to v_top, cruise, brake
            t_1 = ar.div(v_top - R.v, b, "fallback")
            cruise = room - (v_top * v_top - R.v * R.v) * c - v_top * v_top * c
            t_2 = t_1 + ar.div(cruise, v_top, "fallback")
            segs = ((zero, b), (t_1, zero), (t_2, -b), (t_2 + ar.div(v_top, b, "fallback"), zero))
    elif ar.decide(ar.lt(zero, R.v), "fallback.braking"):  # too close to rest at x_stop comfortably
        b_max = ar.num(P.types[R.vtype].decel)
        if ar.decide(ar.lt(zero, room), "fallback.ahead"):
            b_c = ar.min(ar.div(R.v * R.v, 2 * room, "fallback"), b_max)
        else:
            # Past x_stop (a plan handed back on the lane): at b if it can rest before
            # L_b − fallback_stop, else at what that takes, up to its maximum.
            end = ar.num(P.L_b - P.fallback_stop) - R.x
            b_c = ar.min(ar.max(b, ar.div(R.v * R.v, 2 * end, "fallback")), b_max) if ar.decide(
                ar.lt(zero, end), "fallback.lane_left") else b_max
        segs = ((zero, -b_c), (ar.div(R.v, b_c, "fallback"), zero))
    else:  # at rest past x_stop
        segs = ((zero, zero),)
    traj = Trajectory(R.x, R.v, segs)
    return Plan(controller, ("fallback",), True, (VehiclePlan(R.id, R.vtype, "ramp", traj),),
                order={"ramp": (R.id,)})


def decide_or_fallback(ar: Arith, P: Params, nb: Neighbourhood, controller: str | Controller) -> Plan:
    """What the controller does when p is the only candidate (the unit the proofs cover)."""
    ctl = as_controller(controller)
    plan = decide(ar, P, nb, ctl)
    return plan if plan is not None else fallback_of(ar, P, nb.R, ctl)


def fallback_of(ar: Arith, P: Params, R: Vehicle, controller: str | Controller) -> Plan:
    """The controller's own ``fallback`` (default: ``fallback``), named after it."""
    ctl = as_controller(controller)
    if ctl.fallback is None:
        return fallback(ar, P, R, ctl.name)
    result = ctl.fallback(ar, P, R)
    return result if result.controller == ctl.name else replace(result, controller=ctl.name)


def plan(state: MergeState, controller: str | Controller, P: Params = DEFAULT, ar: Arith = FLOAT,
         admit: Admit | None = None, budget: int | None = None) -> Plan:
    """The decision for ramp vehicle ``state.R`` over the whole state.

    Unchecked (``paper``), the controller cooperates with the §3.2.1 vehicle, whatever
    follows; ``checked`` (``reference``), it tries the candidates in the same order and
    takes the first plan that is feasible for its neighbourhood (``decide``, what the
    shape proofs explore) and keeps the check spacing to every other vehicle of the
    state (``safety.traffic_conditions``, the pair lemma's premise, along their own
    plans for vehicles on other decisions); if none does, with ``gaps`` the gaps of the
    outer lane front to back (``gap.accept`` for reference, the same two checks), else
    ``fallback``.  No vehicle of ``state.untouchable`` is ever p.

    A caller may only narrow the choice, never widen it: ``admit`` refuses plans that
    pass every check (the experiment's shield gates), ``budget`` tries at most that many
    candidates.  Whatever is taken is still one of the proved decisions (a checked plan
    of some candidate or gap, or ``fallback``)."""
    ctl = as_controller(controller)
    cands = [p for p in candidates(ar, P, state) if p.id not in state.untouchable] if ctl.cooperates else []
    if not cands and not ctl.gaps:
        return Plan(ctl.name, (), False, note="no mainline vehicle to cooperate with")
    if not ctl.checked:
        cands = cands[:1]
    elif budget is not None:
        cands = cands[:budget]
    tries = [neighbourhood(state, p) for p in cands]
    for nb in tries + (gaps(state) if ctl.gaps else []):
        result = decide(ar, P, nb, ctl)
        if result is None:
            continue
        if ctl.checked:
            if not all(c for _, c in traffic_conditions(ar, P, result, state)):
                continue
            if admit is not None and not admit(result, state):
                continue
        return result
    return fallback_of(ar, P, state.R, ctl)
