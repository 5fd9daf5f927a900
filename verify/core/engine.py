"""Discharge the obligations of every explored path with z3; re-check every model exactly.

The driver: explore a shape's paths (``explore_shape``), state each obligation
instance's violation as z3 formulas and hand it to the search (``discharge``).  The
statuses follow SPEC §3 and are made by the rules of ``verify.core.rules`` alone:
``proved`` only when z3 answered unsat; a model becomes a ``counterexample`` only
after ``verify.core.recheck`` reproduced the violation by exact evaluation of the
controller's own code; anything else is ``unknown``.  ``verify.search`` chooses the
queries (heuristics).  The names other modules import from here are re-exported.
"""

from __future__ import annotations

import time
from collections.abc import Iterator

import z3
from mergeproof.strategies.controllers import (
    PLAN_CHECK,
    Controller,
    as_controller,
    decide_or_fallback,
    fallback_of,
)
from mergeproof.strategies.params import DEFAULT, Params
from mergeproof.strategies.plan import Plan, VehiclePlan

from ..search import (
    RICH_FIRST,
    RLIMIT_PER_MS,
    ROUNDS,
    Consts,
    Slicer,
    Solver,
    axioms_for,
    candidates,
    definitions,
    hints,
    model_values,
    tiered,
)
from .domain import Domain, Shape, symbolic_state
from .obligations import Check, checks, everyone
from .rules import Facts, Finding, closed_cover, closed_form, finish, full, in_domain, instantiated
from .symbolic import PathResult, SymArith, explore
from .terms import real

__all__ = ["RLIMIT_PER_MS", "ROUNDS", "Consts", "Finding", "Slicer", "Solver", "axioms_for", "candidates",
           "closed_form", "defined", "definitions", "discharge", "explore_shape", "fresh_context", "full",
           "hints", "in_domain", "model_values", "state_names", "tiered", "timed"]


def state_names(shape: Shape) -> list[str]:
    """The z3 state variables of a shape: position and speed of each of its vehicles."""
    roles = (("p", shape.p), ("pm1", shape.pm1), ("pp1", shape.pp1), ("q", shape.q), ("qp1", shape.qp1))
    names = ["R"] + [n for n, on in roles if on]
    return [f"{n}.{c}" for n in names for c in ("x", "v")]


def defined(pr: PathResult) -> list[z3.BoolRef]:
    """Every other obligation is judged where the path's formulas are defined: a
    division by zero leaves a fresh value unconstrained, which is not a behaviour of
    the controller but a ``defined`` violation, reported as such."""
    return [sc.cond for sc in pr.side]


def timed(solver: Solver, pr: PathResult, facts: Facts, sl: Slicer, vehicles: dict[str, VehiclePlan],
          order: dict, chk: Check, sar: SymArith, hint: set[str], P: Params, plan: Plan | None = None
          ) -> tuple[str, z3.ModelRef | None]:
    """∃t in the check's interval violating it, refuted piece pair by piece pair: on each
    the gaps are quadratics in t, which keeps every query small.  The pieces of each
    trajectory cover [0, ∞), so every pair refuted refutes the whole interval."""
    t = real("t")
    lo, hi = chk.interval
    base = [t >= lo, t >= 0, z3.Not(chk.holds(sar, t))] + (
        [] if hi is None else [t <= hi] if chk.closed else [t < hi])
    a, b = chk.pair
    lane = chk.detail.split(":")[0]
    ids = order.get(lane, ())
    ordered = (a, b) if a in ids and b in ids and ids.index(a) < ids.index(b) else (
        (b, a) if a in ids and b in ids else None)
    if ordered is None:  # a vehicle outside the plan: the order of reference's own check of the pair
        kind = "room" if chk.traffic == "braking" else "gap"
        ordered = next(((lead, follow) for lead, follow in ((a, b), (b, a))
                        if f"ref.{PLAN_CHECK}{kind}:{lane}:{follow}->{lead}" in pr.labels), None)
    if ordered is not None and plan is not None and sl.guards(hint) and closed_cover(
            solver, facts, sl, plan, vehicles, lane, ordered, base[:2] + base[3:], t, hint, sar, P,
            room=chk.traffic == "braking") == "unsat":
        return "unsat", None  # every piece pair at once
    worst = "unsat"
    for pa in vehicles[a].traj.pieces(sar):
        for pb in vehicles[b].traj.pieces(sar):
            bounds = [t >= pa.t0, t >= pb.t0] + [t < e for e in (pa.t1, pb.t1) if e is not None]
            if ordered is not None and plan is not None and sl.guards(hint):
                # reference checked this pair itself: its closed form is the cheap proof
                pl, pf = (pa, pb) if ordered == (a, b) else (pb, pa)
                r, m = closed_form(solver, pr, facts, sl, plan, vehicles, lane, ordered, pl, pf,
                                   base[:2] + base[3:] + bounds, t, hint, sar, P,
                                   room=chk.traffic == "braking")
                if r == "unsat":
                    continue
            r, m = tiered(solver, pr, facts, sl, base + bounds, hint, sar.axioms, defined(pr))
            if r == "sat":
                return r, m
            if r == "unknown":
                worst = r
    return worst, None


def fresh_context() -> None:
    """Start a job in a new default z3 context.  z3's answers (models, and which query
    within a resource limit succeeds) depend on the terms it has seen before — their ids
    order its variables — so without this a worker's result for a shape would depend on
    which shapes that worker happened to be handed first."""
    z3.z3._main_ctx = None  # z3.main_ctx() makes a new one on first use


def explore_shape(controller: str | Controller, shape: Shape, dom: Domain, P: Params, timeout_ms: int = 10_000
                  ) -> tuple[Solver, list[PathResult]]:
    """Every path of the controller's decision for one neighbourhood shape.

    For a controller with ``exits`` (``reference``), the failing side of each of its
    checks ends in ``fallback``; the fallback plan is explored once more,
    unconditionally — over the whole domain, a weaker hypothesis than any particular
    way of getting there — and stands for all of them (``extra["exits"]``: how many
    checks lead to it).  Any other controller has both sides of every decide explored.
    """
    ctl = as_controller(controller)
    nb, dom_cs = symbolic_state(shape, dom, P)
    solver = Solver(dom_cs, timeout_ms)
    paths = explore(lambda ar: decide_or_fallback(ar, P, nb, ctl), oracle=solver.oracle, exits=ctl.exits,
                    memo=solver.terms, fast=True)
    exits = [e for pr in paths for e in pr.exits]
    if exits:
        fb = explore(lambda ar: fallback_of(ar, P, nb.R, ctl), oracle=solver.oracle, tag="fb.",
                     memo=solver.terms, fast=True)
        for pr in fb:
            pr.extra["exits"] = exits
        paths += fb
    return solver, paths


def discharge(controller: str | Controller, shape: Shape, dom: Domain | None = None, P: Params = DEFAULT,
              only: set[str] | None = None, timeout_ms: int = 10_000,
              explored: tuple[Solver, list[PathResult]] | None = None) -> Iterator[Finding]:
    """Every obligation instance of every path of ``shape``; ``coverage``/``vacuity``
    are global and handled by ``verify.prove``."""
    dom = dom or Domain()
    nb, _ = symbolic_state(shape, dom, P)
    solver, paths = explored or explore_shape(controller, shape, dom, P, timeout_ms)
    names = state_names(shape)
    seen_side: set[tuple] = set()
    for pr in paths:
        plan = pr.value
        if pr.error is not None:
            yield Finding("defined", (), shape, f"exception: {pr.error!r}", "unknown", 0.0)
            continue
        sl = Slicer(pr, solver.consts)
        # The obligations' own terms (and any fresh variables they need); the plan check's
        # terms, built during exploration, are found in the shape's memo.
        sar = SymArith([], memo=solver.terms, fast=True)
        facts = Facts(pr, sar.axioms)
        if only is None or "defined" in only:
            for sc in pr.side:
                # By term (hash-consed ids), not by its printout: z3's printer elides large
                # terms, so two different conditions could print alike.
                key = (sc.cond.get_id(), sc.eq, tuple(g.get_id() for g in sc.pc))
                if key in seen_side:
                    continue
                seen_side.add(key)
                t0 = time.perf_counter()
                own = Facts(pr, [], side=False)  # a side condition may not assume itself
                # Under its own path condition at once: the definitions alone refuted 7 of
                # 257 on shapes 28, 39, 80 and 12 (each condition rests on the guards before it).
                r, m = full(solver, pr, own, [], [z3.Not(sc.cond)], list(sc.pc))
                yield finish(controller, shape, dom, P, plan.path, "defined", f"{sc.what} in Eq {sc.eq}",
                             r, m, candidates(m, names) if m is not None else (),
                             time.perf_counter() - t0)
        vehicles = {v.id: v for v in everyone(sar, plan, nb)[0]}
        done: dict[tuple, tuple[Check, Finding]] = {}  # this path's findings, by instance
        for chk in strongest_first(checks(sar, P, plan, nb, sar.num(dom.post_merge))):
            if only is not None and chk.obligation not in only:
                continue
            t0 = time.perf_counter()
            strong = done.get(stronger(chk)) if only is None else None
            if strong is not None and instantiated(solver, sar, strong[0], strong[1], chk) == "unsat":
                f = finish(controller, shape, dom, P, plan.path, chk.obligation, chk.detail, "unsat", None,
                           (), time.perf_counter() - t0, chk.traffic)
                done[instance_key(chk)] = (chk, f)
                yield f
                continue
            hint = hints(chk.obligation, chk.detail, chk.traffic)
            if chk.interval is None:
                r, m = tiered(solver, pr, facts, sl, [z3.Not(chk.holds(sar, None))], hint, sar.axioms,
                              defined(pr), rich_first=chk.obligation in RICH_FIRST)
            else:
                r, m = timed(solver, pr, facts, sl, vehicles, plan.order, chk, sar, hint, P, plan)
            names_t = names + (["t"] if chk.interval is not None else [])
            f = finish(controller, shape, dom, P, plan.path, chk.obligation, chk.detail, r, m,
                       candidates(m, names_t) if m is not None else (), time.perf_counter() - t0,
                       chk.traffic)
            done[instance_key(chk)] = (chk, f)
            yield f


#: Which instances imply which on one path: gap.continuous in the braking model (Room_ρ
#: for every t) first, since Room_ρ ⇒ gap ≥ S_safe and from the merge (lane-change)
#: instant on it covers gap.merge (gap.lane_change); then the constant model and the
#: instant checks.  ``rules.instantiated`` decides whether an implication really holds.
ORDER = {("gap.continuous", "braking"): 0, ("gap.continuous", "constant"): 1}
INSTANT_LANE = {"gap.merge": "outer", "gap.lane_change": "inner"}


def strongest_first(chks: list[Check]) -> list[Check]:
    return sorted(chks, key=lambda c: ORDER.get((c.obligation, c.traffic), 2 + (c.traffic == "constant")))


def instance_key(chk: Check) -> tuple:
    """An instance by what it is about: the obligation, the model, the lane, the pair."""
    if chk.pair is None:
        return (chk.obligation, chk.detail)
    lane = INSTANT_LANE.get(chk.obligation) or chk.detail.split(":")[0]
    return (chk.obligation, chk.traffic, lane, frozenset(chk.pair))


def stronger(chk: Check) -> tuple | None:
    """The key of the instance that may imply ``chk`` (``rules.instantiated``)."""
    if chk.pair is None or not chk.obligation.startswith("gap."):
        return None
    _, traffic, lane, pair = instance_key(chk)
    if chk.obligation == "gap.continuous":
        return ("gap.continuous", "braking", lane, pair) if traffic == "constant" else None
    if traffic == "braking":
        return ("gap.continuous", "braking", lane, pair)
    return (chk.obligation, "braking", lane, pair)
