"""``--cross-check``: a second opinion from cvc5 on every ``proved`` of the shape proofs.

A ``proved`` is z3's *unsat* of queries built in the trusted core (``verify.core.rules``,
asked through ``verify.search.Solver``).  Here each shape is proved again exactly as
``prove`` does it (``explore_shape`` then ``discharge``, a fresh z3 context, resource
limits, so the same queries and the same answers), with the proof's solver wrapped in a
``Recorder`` that changes nothing it passes on and keeps, for every unsat answer, the
SMT-LIB that z3 exports of that very assertion set (the domain and the query, as
``rules.ask`` asserts them).  cvc5 then answers each of them from that text alone,
through its own SMT-LIB parser:

* ``unsat`` — cvc5 agrees;
* ``sat`` — a DISAGREEMENT: the obligation it belongs to is named and the verb exits 1;
* ``unknown`` (its resource limit or the wall-clock guard) — not cross-checked, counted.

The unit of an instance's queries is every unsat answer z3 gave while that instance
was being discharged (a superset of the ones its ``proved`` rests on: a closed-form
try whose second half failed leaves an unsat that the status did not need); one read
off a stronger instance by structure alone asks nothing and rests on that one's.  Branch
pruning during exploration (``coverage``) and the lemma proofs (``pair``, ``shield``)
ask their own solvers and are not covered.

The result is a key of its own, ``cross_check``, beside ``obligations`` in the
``mergeproof.proof/1`` report (as ``lemmas`` is): the SPEC's obligation objects keep
exactly their fields.  cvc5's budget is a resource limit (deterministic, like z3's),
with a wall-clock guard; only ``seconds`` measure the machine.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Any

import z3
from mergeproof.scenarios.campaign import Campaign
from mergeproof.strategies.params import DEFAULT, Params

from .campaign import from_args
from .core.domain import Domain, Shape, for_controller
from .core.engine import discharge, explore_shape, fresh_context

CVC5_MS = 10_000  # wall-clock guard per query
# cvc5 resource units per query. Measured on shape 0 (78 queries): 10^5 leaves 2 unknown,
# 10^6 answers all 78 in about 20 s; cvc5's nonlinear procedures do not meter every step,
# so the wall-clock guard still matters (one query ran 14 s under 10^5 units).
CVC5_RLIMIT = 1_000_000
LOGIC = "QF_NRA"
AGREES, DISAGREES, UNCHECKED = "agrees", "DISAGREES", "not_cross_checked"


@dataclass
class Instance:
    """One proved obligation instance and the indices of its unsat queries."""

    obligation: str
    path: tuple[str, ...]
    traffic: str
    detail: str
    queries: list[int]


@dataclass
class ShapeCheck:
    """The cross-check of one shape: its proved instances and cvc5's answer to each query."""

    shape: str
    instances: list[Instance]
    answers: list[str]
    seconds: float = 0.0


@dataclass
class Recorder:
    """The proof's solver, unchanged, with the SMT-LIB of every unsat answer kept.

    Passed to ``discharge`` in place of the solver: every query still goes to it, and
    its answer comes back untouched, so the statuses are the proof's own."""

    solver: Any  # verify.search.Solver
    texts: list[str] = field(default_factory=list)
    index: dict[frozenset[int], int] = field(default_factory=dict)
    since: list[int] = field(default_factory=list)  # unsat queries since the last finding

    @property
    def consts(self) -> Any:
        return self.solver.consts

    @property
    def terms(self) -> dict:
        return self.solver.terms

    def check(self, fs: list[z3.BoolRef], short: bool = False, ms: int | None = None
              ) -> tuple[str, z3.ModelRef | None]:
        r, m = self.solver.check(fs, short, ms)
        if r == "unsat":
            key = frozenset(f.get_id() for f in fs)
            k = self.index.get(key)
            if k is None:
                k = self.index[key] = len(self.texts)
                self.texts.append(smt2(self.solver.domain, fs))
            self.since.append(k)
        return r, m

    def oracle(self, cond: z3.BoolRef, axioms: list[z3.BoolRef], guards: list[z3.BoolRef]) -> str:
        return self.solver.oracle(cond, axioms, guards)

    def take(self) -> list[int]:
        out = sorted(set(self.since))
        self.since.clear()
        return out


def smt2(domain: list[z3.BoolRef], fs: list[z3.BoolRef]) -> str:
    """The SMT-LIB z3 exports of the assertion set ``rules.ask`` checks."""
    s = z3.SolverFor(LOGIC)
    s.add(*domain)
    s.add(*fs)
    return s.to_smt2()


def cvc5_answer(text: str, rlimit: int = CVC5_RLIMIT, ms: int = CVC5_MS) -> str:
    """cvc5's answer to an SMT-LIB query: "unsat", "sat" or "unknown"."""
    import cvc5

    tm = cvc5.TermManager()
    slv = cvc5.Solver(tm)
    slv.setOption("rlimit-per", str(rlimit))
    slv.setOption("tlimit-per", str(ms))
    slv.setLogic(LOGIC)
    parser = cvc5.InputParser(slv)
    parser.setStringInput(cvc5.InputLanguage.SMT_LIB_2_6, text, "query")
    sm = parser.getSymbolManager()
    result = None
    while True:
        cmd = parser.nextCommand()
        if cmd.isNull():
            break
        if cmd.getCommandName() == "check-sat":
            result = slv.checkSat()
        else:
            cmd.invoke(slv, sm)
    if result is None:
        raise ValueError("the exported query has no check-sat")
    return "unsat" if result.isUnsat() else "sat" if result.isSat() else "unknown"


def check_shape(job: tuple[str, Shape, Domain, Params, int, int, int, frozenset[str] | None, str | None]
                ) -> ShapeCheck:
    """Prove one shape as ``prove_shape`` does (``only``: its obligations; ``case``: only
    paths through it), recording its unsat queries; cvc5 answers each one of a ``proved``."""
    controller, shape, dom, P, timeout_ms, rlimit, ms, only, case = job
    t0 = time.perf_counter()
    fresh_context()
    solver, paths = explore_shape(controller, shape, dom, P, timeout_ms)
    paths = [pr for pr in paths if case is None or pr.error is not None or case in pr.value.path]
    rec = Recorder(solver)
    instances = []
    for f in discharge(controller, shape, dom, P, set(only) if only else None, timeout_ms,
                       (rec, paths)):  # type: ignore[arg-type]
        qs = rec.take()
        if f.status == "proved" and not qs:
            # Read off a stronger instance by structure alone (``rules.instantiated`` with
            # ``rules.entails``: Room_ρ ⇒ apart on the same interval): it rests on that
            # instance's queries — the braking one of its pair, discharged just before it.
            qs = next((list(i.queries) for i in reversed(instances)
                       if (i.path, i.detail, i.traffic) == (f.path, f.detail, "braking")), [])
        if f.status == "proved":
            instances.append(Instance(f.obligation, f.path, f.traffic, f.detail, qs))
    # Only the queries of proved instances, numbered anew in order of first use.
    used = sorted({q for inst in instances for q in inst.queries})
    renumber = {q: k for k, q in enumerate(used)}
    for inst in instances:
        inst.queries = [renumber[q] for q in inst.queries]
    answers = [cvc5_answer(rec.texts[q], rlimit, ms) for q in used]
    return ShapeCheck(shape.key, instances, answers, time.perf_counter() - t0)


def cross_check(controller: str, shape_list: list[Shape] | None = None, pool: Campaign | None = None,
                only: frozenset[str] | None = None, case: str | None = None,
                dom: Domain | None = None, P: Params = DEFAULT, timeout_ms: int = 10_000,
                rlimit: int = CVC5_RLIMIT, ms: int = CVC5_MS) -> dict[str, Any]:
    """The ``cross_check`` object of a proof report (shapes in order, whatever the executor);
    ``only`` and ``case`` as ``prove`` took them (obligations proved, paths reported)."""
    import cvc5

    dom = dom or Domain()
    t0 = time.perf_counter()
    jobs = [(controller, s, dom, P, timeout_ms, rlimit, ms, only, case)
            for s in for_controller(controller, shape_list)]
    done = list((pool or Campaign()).map(check_shape, jobs, lambda j: f"shape {j[1].key}"))
    return summarise(done, cvc5.__version__, rlimit, ms, time.perf_counter() - t0, case)


def summarise(done: Iterable[ShapeCheck], version: str, rlimit: int, ms: int, seconds: float,
              case: str | None = None) -> dict[str, Any]:
    """Per (obligation, path, traffic): agrees, DISAGREES or not_cross_checked; the counts of
    cvc5's answers; every disagreement with its shape (only paths through ``case``, if given)."""
    by: dict[tuple[str, tuple[str, ...], str], dict[str, Any]] = {}
    counts = {"unsat": 0, "sat": 0, "unknown": 0}
    disagreements = []
    for sc in done:
        kept = [inst for inst in sc.instances if case is None or case in inst.path]
        for q in sorted({q for inst in kept for q in inst.queries}):
            counts[sc.answers[q]] += 1
        for inst in kept:
            e = by.setdefault((inst.obligation, inst.path, inst.traffic), {
                "id": inst.obligation, "path": list(inst.path), "traffic": inst.traffic, "instances": 0,
                "queries": 0, "unsat": 0, "sat": 0, "unknown": 0})
            e["instances"] += 1
            for q in inst.queries:
                a = sc.answers[q]
                e["queries"] += 1
                e[a] += 1
                if a == "sat":
                    disagreements.append({"id": inst.obligation, "path": list(inst.path),
                                          "traffic": inst.traffic, "detail": inst.detail, "shape": sc.shape})
    entries = []
    for _, e in sorted(by.items(), key=lambda kv: (kv[0][1], kv[0][0], kv[0][2])):
        e["status"] = DISAGREES if e["sat"] else UNCHECKED if e["unknown"] else AGREES
        entries.append(e)
    return {"solver": f"cvc5 {version}", "logic": LOGIC, "rlimit_per_query": rlimit, "guard_ms": ms,
            "queries": counts, "obligations": entries, "disagreements": disagreements,
            "summary": {k: sum(1 for e in entries if e["status"] == k)
                        for k in (AGREES, DISAGREES, UNCHECKED)},
            "seconds": round(seconds, 1)}


def attach(report: dict[str, Any], controller: str, shape_list: list[Shape] | None = None,
           pool: Campaign | None = None, only: frozenset[str] | None = None, case: str | None = None,
           rlimit: int = CVC5_RLIMIT, ms: int = CVC5_MS) -> list[str]:
    """Cross-check a proof report in place (its ``cross_check`` key); the shortfalls: one
    line per disagreement, naming the obligation, its path and model and the shape."""
    report["cross_check"] = cross_check(controller, shape_list, pool, only, case, rlimit=rlimit, ms=ms)
    return shortfalls(report["cross_check"])


def shortfalls(cc: dict[str, Any]) -> list[str]:
    """One line per disagreement, naming the obligation, its path and model and the shape."""
    return [f"cvc5 DISAGREES: {d['id']} ({d['traffic']}) on {' > '.join(d['path'])} [{d['detail']}], "
            f"shape {d['shape']}: z3 unsat, cvc5 sat" for d in cc["disagreements"]]


def describe(cc: dict[str, Any]) -> str:
    """One line: how many proved instances cvc5 agrees with, and what it could not answer."""
    s, q = cc["summary"], cc["queries"]
    return (f"cross-check ({cc['solver']}): {s[AGREES]} obligations agree, {s[DISAGREES]} DISAGREE, "
            f"{s[UNCHECKED]} not cross-checked; queries: {q['unsat']} unsat, {q['sat']} sat, "
            f"{q['unknown']} unknown of {sum(q.values())}")


def cross_checked(args: Any, report: dict[str, Any], shape_list: list[Shape] | None) -> list[str]:
    """``--cross-check``: cvc5's second opinion (``verify.crosscheck``) on stderr and in
    ``report``; the disagreements."""
    if not getattr(args, "cross_check", False):
        return []
    ob = getattr(args, "obligation", None)
    if ob == "shield":  # the shield's own proof only: no shape was proved
        shape_list = []
    # As ``prove`` narrows the work (merge.proved rests on every obligation).
    only = frozenset([ob]) if ob and ob != "merge.proved" else None
    with from_args(args, "prove") as pool:
        out = attach(report, report["controller"], shape_list, pool, only, getattr(args, "case", None))
    for line in [describe(report["cross_check"]), *out]:
        print(line, file=sys.stderr)
    return out


__all__ = ["AGREES", "DISAGREES", "UNCHECKED", "Recorder", "ShapeCheck", "attach", "check_shape",
           "cross_check", "cross_checked", "cvc5_answer", "describe", "shortfalls", "smt2",
           "summarise"]
