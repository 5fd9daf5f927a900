"""Discharge the obligations of every explored path with z3; re-check every model exactly.

The statuses follow SPEC §3: ``proved`` only when z3 answered unsat; a model becomes
a ``counterexample`` only after ``verify.recheck`` reproduced the violation by exact
evaluation of the controller's own code; anything else is ``unknown``.
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from fractions import Fraction

import z3

from strategies.arith import ExactArith
from strategies.controllers import PLAN_CHECK, decide_or_fallback, fallback
from strategies.kinematics import Piece, common, gap_ge
from strategies.params import DEFAULT, Params
from strategies.plan import Plan, VehiclePlan
from strategies.safety import check_spacing
from strategies.safety import occupancy as safety_occupancy

from . import recheck
from .domain import Domain, Shape, symbolic_state
from .domain import conditions as domain_conditions
from .obligations import Check, checks, everyone
from .symbolic import PathResult, SymArith, explore


@dataclass
class Finding:
    """The outcome of one obligation instance on one explored path."""

    obligation: str
    path: tuple[str, ...]
    shape: Shape
    detail: str
    status: str  # proved | counterexample | unknown
    seconds: float
    values: dict[str, Fraction] | None = None  # the state of a counterexample / witness
    margin: float | None = None
    note: str = ""


RLIMIT_PER_MS = 1_000


@dataclass
class Solver:
    """Queries over the domain.  Each query gets a fresh, non-incremental z3 solver:
    z3's incremental mode (push/pop) turns off the nlsat pipeline and was up to 300x
    slower on these nonlinear queries."""

    domain: list[z3.BoolRef]
    timeout_ms: int = 10_000
    seed: int = 0
    short_ms: int = 1_000  # slices: a cheap try before the next, larger query
    cache: dict = field(default_factory=dict)
    consts: Consts = field(default_factory=lambda: Consts())

    def check(self, fs: list[z3.BoolRef], short: bool = False, ms: int | None = None
              ) -> tuple[str, z3.ModelRef | None]:
        """sat / unsat / unknown of ``fs`` over the domain within ``ms`` (default: the
        long timeout, or the short one)."""
        # z3 hash-conses terms: re-running the controller on another path rebuilds equal
        # formulas with equal ids, so a refuted query is never asked twice (unsat is
        # final whatever the timeout).  The cache keeps the formulas alive, so their
        # ids cannot be recycled.
        key = frozenset(f.get_id() for f in fs)
        if key in self.cache:
            return self.cache[key][0], None
        r, m = self._check(fs, ms if ms is not None else self.short_ms if short else self.timeout_ms)
        if r == "unsat":
            self.cache[key] = (r, list(fs))
        return r, m

    def _check(self, fs: list[z3.BoolRef], ms: int) -> tuple[str, z3.ModelRef | None]:
        # The budget is z3's resource limit, not wall-clock time, so that the same
        # inputs give the same answers (and bytes) on a loaded machine too: RLIMIT_PER_MS
        # units are about a millisecond here.  The wall-clock timeout is only a guard.
        s = z3.SolverFor("QF_NRA")
        s.set("rlimit", ms * RLIMIT_PER_MS)
        s.set("timeout", 20 * ms)
        s.set("random_seed", self.seed)
        s.add(*self.domain)
        s.add(*fs)
        r = s.check()
        if r == z3.sat:
            return "sat", s.model()
        return ("unsat" if r == z3.unsat else "unknown"), None

    def oracle(self, cond: z3.BoolRef, axioms: list[z3.BoolRef], guards: list[z3.BoolRef]) -> str:
        """Branch feasibility: a slice first (cheap, and its unsat is final), then the
        full path condition with a short timeout; unknown keeps the branch."""
        r, _ = self.check(axioms_for(axioms, [cond], self.consts) + [cond], short=True)
        if r == "unsat":
            return r
        return self.check(axioms + guards + [cond], short=True)[0]


def model_values(m: z3.ModelRef, names: list[str], digits: int | None = 6) -> dict[str, Fraction]:
    """The state variables of a model, as decimals of ``digits`` places (what a scenario
    file can carry; None: the model's exact rationals)."""
    out: dict[str, Fraction] = {}
    for n in names:
        v = m.eval(z3.Real(n), model_completion=True)
        if z3.is_algebraic_value(v):
            v = v.approx(20)
        f = Fraction(v.numerator_as_long(), v.denominator_as_long())
        out[n] = f if digits is None else Fraction(round(f * 10**digits), 10**digits)
    return out


def candidates(m: z3.ModelRef, names: list[str], seed: int = 0, tries: int = 24
               ) -> Iterator[dict[str, Fraction]]:
    """States to re-check for a model: its decimal roundings, then small seeded
    perturbations of them (z3 likes models on a guard's boundary, which rounding can
    push across), last the exact model itself."""
    import random

    base = model_values(m, names, 6)
    yield base
    yield model_values(m, names, 3)
    rng = random.Random(seed)
    for k in range(tries):
        scale = Fraction(1, 10 ** (3 - k % 3))
        yield {n: v + Fraction(rng.randint(-100, 100), 100) * scale for n, v in base.items()}
    yield model_values(m, names, None)


def state_names(shape: Shape) -> list[str]:
    names = ["R", "p"] + [n for n, on in (("pm1", shape.pm1), ("pp1", shape.pp1), ("q", shape.q),
                                           ("qp1", shape.qp1)) if on]
    return [f"{n}.{c}" for n in names for c in ("x", "v")]


class Consts:
    """The uninterpreted constants of terms, memoised by term id for a whole shape: z3
    hash-conses terms, so every path and obligation of a shape meets the same subterms
    again.  The memo keeps its terms alive, so that no id is recycled under it."""

    def __init__(self) -> None:
        self.ids: dict[int, frozenset[str]] = {}
        self.keep: list[z3.ExprRef] = []

    def of(self, e: z3.ExprRef) -> frozenset[str]:
        k = e.get_id()
        r = self.ids.get(k)
        if r is not None:
            return r
        if z3.is_const(e) and e.decl().kind() == z3.Z3_OP_UNINTERPRETED:
            r = frozenset([e.decl().name()])
        else:
            r = frozenset().union(*[self.of(c) for c in e.children()]) if e.num_args() else frozenset()
        self.ids[k] = r
        self.keep.append(e)
        return r


def axioms_for(axioms: list[z3.BoolRef], fs: list[z3.BoolRef], consts: Consts,
               defs: dict[str, list[z3.BoolRef]] | None = None) -> list[z3.BoolRef]:
    """The defining axioms of the fresh variables ``fs`` mention, transitively
    (``defs``: ``definitions(axioms)``, if the caller keeps it)."""
    defs = definitions(axioms, consts) if defs is None else defs
    seen: set[str] = set()
    # Sorted: set order follows Python's per-process string hashing, and the order of a
    # query's hypotheses steers z3 — sorting keeps runs byte-identical.
    todo = [n for f in fs for n in sorted(consts.of(f)) if "!" in n]
    out: list[z3.BoolRef] = []
    taken: set[int] = set()
    while todo:
        n = todo.pop()
        if n in seen:
            continue
        seen.add(n)
        for ax in defs.get(n, []):
            if ax.get_id() not in taken:
                taken.add(ax.get_id())
                out.append(ax)
                todo += [m for m in sorted(consts.of(ax)) if "!" in m and m not in seen]
    return out


def definitions(axioms: list[z3.BoolRef], consts: Consts) -> dict[str, list[z3.BoolRef]]:
    """Fresh variable name -> the axioms that mention it."""
    defs: dict[str, list[z3.BoolRef]] = {}
    for ax in axioms:
        for n in consts.of(ax):
            if "!" in n:
                defs.setdefault(n, []).append(ax)
    return defs


class Slicer:
    """Pick the hypotheses a query needs: the defining axioms of the fresh variables it
    mentions (transitively) and, optionally, guards by label.  Dropping hypotheses only
    weakens the query, so an ``unsat`` on a slice is an ``unsat`` on the whole."""

    def __init__(self, pr: PathResult, consts: Consts) -> None:
        self.consts = consts
        self.pr = pr
        self.defs = definitions(pr.axioms, consts)

    def axioms_for(self, fs: list[z3.BoolRef]) -> list[z3.BoolRef]:
        return axioms_for(self.pr.axioms, fs, self.consts, self.defs)

    def guards(self, labels: set[str]) -> list[z3.BoolRef]:
        return [g for g, lab in zip(self.pr.guards, self.pr.labels, strict=True) if lab in labels]

    def case_guards(self) -> list[z3.BoolRef]:
        """The case logic's guards and reference's checks along it, without the checks
        on the finished plan (``strategies.safety``: the heavy nonlinear part)."""
        return [g for g, lab in zip(self.pr.guards, self.pr.labels, strict=True)
                if not lab.removeprefix("not ").startswith("ref." + PLAN_CHECK)]


def hints(obligation: str, detail: str) -> set[str]:
    """Labels of reference's own checks that an obligation instance rests on."""
    if obligation in ("actuation", "speed") and ":" not in detail and " " not in detail:
        return {f"ref.plan.{obligation}:{detail}"}
    if obligation == "speed":
        return {"ref.plan.speed.merge"}
    if obligation == "lane.end":
        return {"ref.plan.lane.end"}
    if obligation in ("gap.continuous", "gap.merge", "gap.lane_change"):
        pair = detail.split(":")[-1]
        lane = {"gap.merge": "outer", "gap.lane_change": "inner"}.get(obligation) or detail.split(":")[0]
        a, b = pair.split("~")
        return {f"ref.plan.gap:{lane}:{a}->{b}", f"ref.plan.gap:{lane}:{b}->{a}", f"ref.plan.speed:{a}",
                f"ref.plan.speed:{b}"}
    return set()


#: Escalating timeouts (ms) of ``tiered``: nlsat's time on these queries is erratic —
#: a slice can time out where the whole path condition is refuted at once, and the
#: other way round — so every query form gets a short try before any gets a long one.
ROUNDS = (300, 2_000)


def tiered(solver: Solver, pr: PathResult, sl: Slicer, viol: list[z3.BoolRef], hint: set[str],
           extra_axioms: list[z3.BoolRef]) -> tuple[str, z3.ModelRef | None]:
    """Slices of the path condition (reference's own check of the fact, then the case
    logic's guards too) and the whole of it, in rounds of growing timeouts.  Dropping
    hypotheses only weakens a query, so unsat on a slice is final; a model is only ever
    taken from the whole path condition."""
    core = extra_axioms + viol
    g = sl.guards(hint)
    # With reference's own check of the fact at hand, the bare slice only adds a sat.
    slices = [g, sl.case_guards() + g] if g else [[], sl.case_guards()]
    queries = [sl.axioms_for(core + gs) + gs + core for gs in slices]
    r, m = "unknown", None
    for ms in ROUNDS:
        for q in list(queries):
            r, _ = solver.check(q, ms=ms)
            if r == "unsat":
                return r, None
            if r == "sat":
                queries.remove(q)  # a slice's model may not be a path state: never again
        r, m = full(solver, pr, defined(pr) + core, ms=ms)
        if r != "unknown":
            return r, m
    return full(solver, pr, defined(pr) + core)


def full(solver: Solver, pr: PathResult, fs: list[z3.BoolRef], guards: list[z3.BoolRef] | None = None,
         ms: int | None = None) -> tuple[str, z3.ModelRef | None]:
    """``fs`` under the path condition (``guards``, default the whole path's).  On the
    unconditional fallback path a model must also be a state that falls back: one of
    the checks on the way (``exits``) fails."""
    guards = pr.guards if guards is None else guards
    r, m = solver.check(pr.axioms + guards + fs, ms=ms)
    exits = pr.extra.get("exits")
    if r != "sat" or not exits:
        return r, m
    worst = "unsat"
    for e in exits:
        r, m = solver.check(pr.axioms + guards + fs + list(e.axioms) + list(e.pc) + [z3.Not(e.cond)], ms=ms)
        if r == "sat":
            return r, m
        if r == "unknown":
            worst = r
    return worst, None


def defined(pr: PathResult) -> list[z3.BoolRef]:
    """Every other obligation is judged where the path's formulas are defined: a
    division by zero leaves a fresh value unconstrained, which is not a behaviour of
    the controller but a ``defined`` violation, reported as such."""
    return [sc.cond for sc in pr.side]


def timed(solver: Solver, pr: PathResult, sl: Slicer, vehicles: dict[str, VehiclePlan], order: dict,
          chk: Check, sar: SymArith, hint: set[str], P: Params, plan: Plan | None = None
          ) -> tuple[str, z3.ModelRef | None]:
    """∃t in the check's interval violating it, refuted piece pair by piece pair: on each
    the gaps are quadratics in t, which keeps every query small."""
    t = z3.Real("t")
    lo, hi = chk.interval
    base = [t >= lo, t >= 0, z3.Not(chk.holds(sar, t))] + ([t < hi] if hi is not None else [])
    a, b = chk.pair
    lane = chk.detail.split(":")[0]
    ids = order.get(lane, ())
    ordered = (a, b) if a in ids and b in ids and ids.index(a) < ids.index(b) else (
        (b, a) if a in ids and b in ids else None)
    worst = "unsat"
    for pa in vehicles[a].traj.pieces(sar):
        for pb in vehicles[b].traj.pieces(sar):
            bounds = [t >= pa.t0, t >= pb.t0] + [t < e for e in (pa.t1, pb.t1) if e is not None]
            if ordered is not None and plan is not None and sl.guards(hint):
                # reference checked this pair itself: its closed form is the cheap proof
                pl, pf = (pa, pb) if ordered == (a, b) else (pb, pa)
                r, m = closed_form(solver, pr, sl, plan, lane, ordered, pl, pf, base[:2] + base[3:] + bounds,
                                   t, hint, sar, P)
                if r == "unsat":
                    continue
            r, m = tiered(solver, pr, sl, base + bounds, hint, sar.axioms)
            if r == "sat":
                return r, m
            if r == "unknown":
                worst = r
    return worst, None


def closed_form(solver: Solver, pr: PathResult, sl: Slicer, plan: Plan, lane: str, ordered: tuple[str, str],
                pl: Piece, pf: Piece, where: list[z3.BoolRef], t: z3.ArithRef, hint: set[str], sar: SymArith,
                P: Params) -> tuple[str, None]:
    """When ∃t is too hard: the same fact in closed form (SPEC §3 allows either).

    On one piece pair the gap from the planned follower to its planned leader is one
    quadratic, so ``gap_ge`` (endpoints and vertex) decides it on an interval.  It is
    asked on the interval and at the spacing reference's own check uses for this pair
    (built by the same functions, so z3 sees the same terms as in the guard; that
    spacing exceeds S_safe), and a second query shows that every t of the obligation on
    this piece pair (``where``) lies in that interval.
    Both unsat: proved.  Never a counterexample — a closed-form model is no t at which
    the obligation fails — so anything else is unknown.
    """
    lead, follow = ordered
    oa, ob = safety_occupancy(sar, P, plan, lead, lane), safety_occupancy(sar, P, plan, follow, lane)
    if oa is None or ob is None:
        return "unknown", None
    c0, c1 = common(sar, *common(sar, pl.t0, pl.t1, pf.t0, pf.t1), *common(sar, *oa, *ob))
    # At the check's own spacing (> S_safe), so that z3 meets the very atoms of the guard.
    ok = gap_ge(sar, pl, pf, sar.num(P.types[plan.vehicle(lead).vtype].length), c0, c1, check_spacing(sar, P))
    empty = c1 < c0 if c1 is not None else z3.BoolVal(False)
    outside = z3.Or(t < c0, t > c1) if c1 is not None else t < c0
    g = sl.guards(hint)
    for core, bare in (([z3.Not(z3.Or(empty, ok))], False), (where + [outside], True)):
        core = sar.axioms + core
        # Quick tries only: with the guard's own terms this is easy when it works at all.
        # The interval containment is order reasoning over the same terms: first without
        # any definitions at all (fewer hypotheses, so its unsat is as final).
        tries = ([([], 500, False)] if bare else []) + [(g, 500, True), (sl.case_guards() + g, 1_000, True)]
        if not any(solver.check((sl.axioms_for(core + gs) if ax else []) + gs + core, ms=ms)[0] == "unsat"
                   for gs, ms, ax in tries):
            return "unknown", None
    return "unsat", None


def fresh_context() -> None:
    """Start a job in a new default z3 context.  z3's answers (models, and which query
    within a resource limit succeeds) depend on the terms it has seen before — their ids
    order its variables — so without this a worker's result for a shape would depend on
    which shapes that worker happened to be handed first."""
    z3.z3._main_ctx = None  # z3.main_ctx() makes a new one on first use


def explore_shape(controller: str, shape: Shape, dom: Domain, P: Params, timeout_ms: int = 10_000
                  ) -> tuple[Solver, list[PathResult]]:
    """Every path of the controller's decision for one neighbourhood shape.

    The failing side of each of ``reference``'s checks ends in ``fallback`` (its
    ``exits``); the fallback plan is explored once more, unconditionally — over the
    whole domain, a weaker hypothesis than any particular way of getting there — and
    stands for all of them (``extra["exits"]``: how many checks lead to it).
    """
    nb, dom_cs = symbolic_state(shape, dom, P)
    solver = Solver(dom_cs, timeout_ms)
    paths = explore(lambda ar: decide_or_fallback(ar, P, nb, controller), oracle=solver.oracle)
    exits = [e for pr in paths for e in pr.exits]
    if exits:
        fb = explore(lambda ar: fallback(ar, P, nb.R, controller), oracle=solver.oracle, tag="fb.")
        for pr in fb:
            pr.extra["exits"] = exits
        paths += fb
    return solver, paths


def discharge(controller: str, shape: Shape, dom: Domain | None = None, P: Params = DEFAULT,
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
        if only is None or "defined" in only:
            for sc in pr.side:
                key = (str(sc.cond), sc.eq, tuple(g.get_id() for g in sc.pc))
                if key in seen_side:
                    continue
                seen_side.add(key)
                t0 = time.perf_counter()
                core = [z3.Not(sc.cond)]
                r, m = solver.check(sl.axioms_for(core) + core, short=True)
                if r != "unsat":
                    r, m = full(solver, pr, core, list(sc.pc))
                yield _finish(controller, shape, dom, P, plan.path, "defined", f"{sc.what} in Eq {sc.eq}",
                              r, m, names, time.perf_counter() - t0)
        sar = SymArith([])
        vehicles = {v.id: v for v in everyone(sar, plan, nb)[0]}
        for chk in checks(sar, P, plan, nb, sar.num(dom.post_merge)):
            if only is not None and chk.obligation not in only:
                continue
            t0 = time.perf_counter()
            hint = hints(chk.obligation, chk.detail)
            if chk.interval is None:
                r, m = tiered(solver, pr, sl, [z3.Not(chk.holds(sar, None))], hint, sar.axioms)
            else:
                r, m = timed(solver, pr, sl, vehicles, plan.order, chk, sar, hint, P, plan)
            yield _finish(controller, shape, dom, P, plan.path, chk.obligation, chk.detail, r, m, names,
                          time.perf_counter() - t0)


def _finish(controller: str, shape: Shape, dom: Domain, P: Params, path: tuple[str, ...], obligation: str,
            detail: str, r: str, m: z3.ModelRef | None, names: list[str], secs: float) -> Finding:
    if r == "unsat":
        return Finding(obligation, path, shape, detail, "proved", secs)
    if r == "unknown" or m is None:
        return Finding(obligation, path, shape, detail, "unknown", secs, note="solver gave up (timeout)")
    first = None
    for values in candidates(m, names + (["t"] if obligation == "gap.continuous" else [])):
        if not in_domain(shape, dom, P, values):
            continue
        verdict = recheck.violation(controller, shape, values, dom, P, path, obligation, detail)
        if verdict.confirmed:
            return Finding(obligation, path, shape, detail, "counterexample", secs, values, verdict.margin,
                           verdict.note)
        first = first or verdict
    note = first.note if first else "no candidate state inside the domain"
    return Finding(obligation, path, shape, detail, "unknown", secs, None, None,
                   f"model not confirmed by exact re-check: {note}")


def in_domain(shape: Shape, dom: Domain, P: Params, values: dict[str, Fraction]) -> bool:
    """A perturbed candidate must still satisfy the domain exactly (the domain's own
    conditions, evaluated over exact rationals)."""
    ar = ExactArith()
    return all(domain_conditions(ar, recheck.neighbourhood(shape, values, ar), dom, P))

