"""Search heuristics of the proofs: which queries to ask, on which slice, how long.

Nothing here makes a status.  Every query goes through the rules of
``verify.core.rules`` (which refuse a slice that is not made of the path's own
formulas), so a bad choice here can only cost a proof, never fake one:

* ``Solver`` — resource limits per query and a cache of refuted formula sets;
* ``Consts``, ``axioms_for``, ``definitions``, ``Slicer`` — slices of a path condition
  (the definitions a query needs, guards by label);
* ``hints`` — which of reference's own checks an obligation instance rests on;
* ``ROUNDS``, ``tiered`` — slices first, the whole path condition last, in rounds of
  growing limits;
* ``model_values``, ``candidates`` — the states a model is re-checked at.
"""

from __future__ import annotations

import random
from collections.abc import Iterator
from dataclasses import dataclass, field
from fractions import Fraction

import z3
from mergeproof.strategies.controllers import PLAN_CHECK

from .core.rules import Facts, ask, full
from .core.symbolic import PathResult

RLIMIT_PER_MS = 1_000  # z3 resource units per "millisecond" of budget: about a millisecond here
WALL_FACTOR = 3  # the wall-clock guard, in budgets
MODELS = 4  # branch-query models kept for ``Solver.oracle``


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


@dataclass
class Solver:
    """Queries over the domain, each in a fresh z3 solver (``verify.core.rules.ask``)."""

    domain: list[z3.BoolRef]
    timeout_ms: int = 10_000
    seed: int = 0
    short_ms: int = 1_000  # slices: a cheap try before the next, larger query
    cache: dict = field(default_factory=dict)
    consts: Consts = field(default_factory=Consts)
    terms: dict = field(default_factory=dict)  # the shape's built terms (``SymArith.cached``)
    models: list = field(default_factory=list)  # the latest models of branch queries (``oracle``)

    def check(self, fs: list[z3.BoolRef], short: bool = False, ms: int | None = None
              ) -> tuple[str, z3.ModelRef | None]:
        """sat / unsat / unknown of ``fs`` over the domain within ``ms`` (default: the
        long timeout, or the short one)."""
        # z3 hash-conses terms: re-running the controller on another path rebuilds equal
        # formulas with equal ids, so a refuted query is never asked twice (unsat is
        # final whatever the limit).  The cache keeps the formulas alive, so their ids
        # cannot be recycled; it only ever holds z3's own unsat of that very set.
        key = frozenset(f.get_id() for f in fs)
        if key in self.cache:
            return self.cache[key][0], None
        ms = ms if ms is not None else self.short_ms if short else self.timeout_ms
        # The budget is z3's resource limit, not wall-clock time, so that the same inputs
        # give the same answers (and bytes) on a loaded machine too.
        r, m = ask(self.domain, fs, ms * RLIMIT_PER_MS, WALL_FACTOR * ms, self.seed)
        if r == "unsat":
            self.cache[key] = (r, list(fs))
        return r, m

    def oracle(self, cond: z3.BoolRef, axioms: list[z3.BoolRef], guards: list[z3.BoolRef]) -> str:
        """Branch feasibility: a slice first (cheap, and its unsat is final), then the
        full path condition with a short timeout; unknown keeps the branch.  A branch side
        that a recent model of the path condition already satisfies is feasible without a
        query: only an unsat prunes, so the paths explored are the same."""
        full = axioms + guards + [cond]
        whole = z3.And(*full)
        if any(z3.is_true(m.eval(whole, model_completion=True)) for m in self.models):
            return "sat"
        r, m = self.check(axioms_for(axioms, [cond], self.consts) + [cond], short=True)
        if r == "unsat":
            return r
        if m is None or not z3.is_true(m.eval(whole, model_completion=True)):
            # (a model of the slice that satisfies the whole path condition is a model of it)
            r, m = self.check(full, short=True)
        if m is not None:
            self.models = [m, *self.models[:MODELS - 1]]
        return r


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
    base = model_values(m, names, 6)
    yield base
    yield model_values(m, names, 3)
    rng = random.Random(seed)
    for k in range(tries):
        scale = Fraction(1, 10 ** (3 - k % 3))
        yield {n: v + Fraction(rng.randint(-100, 100), 100) * scale for n, v in base.items()}
    yield model_values(m, names, None)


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


def hints(obligation: str, detail: str, traffic: str = "constant") -> set[str]:
    """Labels of reference's own checks that an obligation instance rests on."""
    if obligation in ("actuation", "speed") and ":" not in detail and " " not in detail:
        return {f"ref.plan.{obligation}:{detail}"}
    if obligation == "speed":
        return {"ref.plan.speed.merge"}
    if obligation == "lane.end":
        # The plan check bounds x_merge + v_merge ρ + v_merge²/2b, which bounds x_merge
        # only with v_merge ≥ 0: its speed check comes along.
        return {"ref.plan.lane.end", "ref.plan.speed.merge"}
    if obligation in ("gap.continuous", "gap.merge", "gap.lane_change"):
        pair = detail.split(":")[-1]
        lane = {"gap.merge": "outer", "gap.lane_change": "inner"}.get(obligation) or detail.split(":")[0]
        a, b = pair.split("~")
        kind = "room" if traffic == "braking" else "gap"
        return {f"ref.plan.{kind}:{lane}:{a}->{b}", f"ref.plan.{kind}:{lane}:{b}->{a}", f"ref.plan.speed:{a}",
                f"ref.plan.speed:{b}"}
    return set()


#: Escalating limits (ms) of ``tiered``: nlsat's time on these queries is erratic —
#: a slice can time out where the whole path condition is refuted at once, and the
#: other way round — so every query form gets a short try before any gets a long one.
ROUNDS = (500, 2_000)

#: Obligations whose plan check alone (their hint slice) does not refute them, so that
#: ``tiered`` tries the slice with the case logic's guards first: measured on shapes 28,
#: 39 and 6, lane.end's hint slice was sat in 82 of 85 instances (x_merge needs the
#: case's timing too), each a wasted query; for speed and actuation it refutes nearly all.
RICH_FIRST = frozenset({"lane.end"})


def tiered(solver: Solver, pr: PathResult, facts: Facts, sl: Slicer, viol: list[z3.BoolRef], hint: set[str],
           extra_axioms: list[z3.BoolRef], defined: list[z3.BoolRef], rich_first: bool = False
           ) -> tuple[str, z3.ModelRef | None]:
    """Slices of the path condition (reference's own check of the fact, then the case
    logic's guards too) and the whole of it (assuming ``defined``, the side conditions),
    in rounds of growing limits.  Unsat on a slice is final; a model is only ever
    taken from the whole path condition."""
    core = extra_axioms + viol
    g = sl.guards(hint)
    # With reference's own check of the fact at hand, the bare slice only adds a sat.
    slices = [g, sl.case_guards() + g] if g else [[], sl.case_guards()]
    queries = [sl.axioms_for(core + gs) + gs + extra_axioms for gs in slices]
    if rich_first:
        queries.reverse()
    r, m = "unknown", None
    for k, ms in enumerate(ROUNDS):
        # After the first round the richer slice goes first: z3 often refutes it at once
        # where the bare check of the fact runs into a step nlsat does not meter.
        for hyps in list(queries if k == 0 or rich_first else queries[::-1]):
            r = facts.refute(solver, hyps, viol, ms=ms)
            if r == "unsat":
                return r, None
            if r == "sat":
                queries.remove(hyps)  # a slice's model may not be a path state: never again
        r, m = full(solver, pr, facts, defined + extra_axioms, viol, ms=ms)
        if r != "unknown":
            return r, m
    return full(solver, pr, facts, defined + extra_axioms, viol)
