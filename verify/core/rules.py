"""The proof rules: the only code that turns solver answers into statuses (trusted core).

SPEC §3: ``proved`` only when z3 answered unsat; a model becomes a ``counterexample``
only after ``verify.core.recheck`` reproduced the violation by exact evaluation of the
controller's own code at a state inside the domain; anything else is ``unknown``.

Everything here is a rule that can *refuse*.  Which queries are asked, in what order,
on which slice and with what resource limit is chosen by ``verify.search``
(heuristics); those choices can only make a proof fail, because every query they
hand in is checked here first:

* ``answer`` — z3's answer as a word; only ``z3.unsat`` becomes "unsat";
* ``Facts.refute`` — a query's hypotheses must be formulas of the path itself
  (its guards, the definitions of its fresh variables, its ``defined`` side
  conditions), so that dropping some of them — slicing — only ever weakens it;
* ``full`` — the whole path condition; on the unconditional fallback path (explored
  over the whole domain) a model must also fail one of the checks leading there;
* ``closed_form`` — the closed-form proof of a gap, with its premise asserted;
* ``instantiated`` — a weaker instance from a proved stronger one of the same path;
* ``finish`` — the status of one obligation instance.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from fractions import Fraction
from typing import Protocol

import z3
from mergeproof.strategies.arith import ExactArith
from mergeproof.strategies.controllers import Controller
from mergeproof.strategies.kinematics import Piece, gap_ge, windows
from mergeproof.strategies.params import Params
from mergeproof.strategies.plan import Plan, VehiclePlan
from mergeproof.strategies.safety import check_spacing, horizon, pair_interval
from mergeproof.strategies.shield import room_ge

from . import recheck
from .domain import Domain, Shape
from .domain import conditions as domain_conditions
from .obligations import Check
from .symbolic import PathResult, SymArith, term_key
from .terms import real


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
    traffic: str = "constant"  # SPEC §7 model of the instance


class Checker(Protocol):
    """What the rules need of a solver (``verify.search.Solver``)."""

    def check(self, fs: list[z3.BoolRef], short: bool = False, ms: int | None = None
              ) -> tuple[str, z3.ModelRef | None]: ...


class Slices(Protocol):
    """Subsets of a path's hypotheses (``verify.search.Slicer``); ``Facts`` checks them."""

    def axioms_for(self, fs: list[z3.BoolRef]) -> list[z3.BoolRef]: ...
    def guards(self, labels: set[str]) -> list[z3.BoolRef]: ...
    def case_guards(self) -> list[z3.BoolRef]: ...


def answer(r: z3.CheckSatResult) -> str:
    """z3's answer as a word: "unsat" for unsat and for nothing else."""
    if r == z3.unsat:
        return "unsat"
    return "sat" if r == z3.sat else "unknown"


def ask(domain: list[z3.BoolRef], fs: list[z3.BoolRef], rlimit: int, timeout_ms: int, seed: int = 0
        ) -> tuple[str, z3.ModelRef | None]:
    """One z3 query over the domain: a fresh, non-incremental solver (z3's incremental
    mode turns off the nlsat pipeline, up to 300x slower on these queries) within a
    resource limit (deterministic, unlike wall-clock time, which is only a guard)."""
    s = z3.SolverFor("QF_NRA")
    s.set("rlimit", rlimit)
    s.set("timeout", timeout_ms)
    s.set("random_seed", seed)
    ctx = s.ctx.ref()
    for f in (*domain, *fs):
        # z3's own ``add`` re-casts every formula first: a third of a query's cost here.
        if isinstance(f, z3.BoolRef) and f.ctx == s.ctx:
            z3.Z3_solver_assert(ctx, s.solver, f.as_ast())
        else:
            s.add(f)
    r = answer(s.check())
    return r, (s.model() if r == "sat" else None)


class Facts:
    """The formulas a query on one path may assume: its guards, the definitions of its
    fresh variables, the definitions of the obligation's own fresh variables (``extra``)
    and — except for the ``defined`` obligation itself (``side=False``) — its side
    conditions, which ``defined`` proves on their own."""

    def __init__(self, pr: PathResult, extra: list[z3.BoolRef], side: bool = True) -> None:
        fs = [*pr.axioms, *pr.guards, *((sc.cond for sc in pr.side) if side else ())]
        self.ids = frozenset(f.get_id() for f in fs)
        self.extra = extra  # read at each query: it may grow while obligations are built
        self.conjuncts: dict[int, frozenset[int]] = {}  # ``entailing``'s reading of a guard

    def admits(self, hyps: Iterable[z3.BoolRef]) -> bool:
        extra = {f.get_id() for f in self.extra}
        return all(h.get_id() in self.ids or h.get_id() in extra for h in hyps)

    def refute(self, checker: Checker, hyps: list[z3.BoolRef], goal: list[z3.BoolRef],
               short: bool = False, ms: int | None = None) -> str:
        """Is ``goal`` (a violation) impossible under ``hyps``?  Only hypotheses of the
        path count — anything else could make the query unsat for the wrong reason —
        and only "unsat" is a refutation; a model of a slice is never a counterexample."""
        if not self.admits(hyps):
            return "unknown"
        return checker.check(hyps + goal, short=short, ms=ms)[0]


def full(checker: Checker, pr: PathResult, facts: Facts, hyps: list[z3.BoolRef], goal: list[z3.BoolRef],
         guards: list[z3.BoolRef] | None = None, ms: int | None = None) -> tuple[str, z3.ModelRef | None]:
    """``goal`` under the path condition (``guards``, default the whole path's) and
    ``hyps``.  On the unconditional fallback path a model must also be a state that
    falls back: one of the checks on the way (``exits``) fails; unsat under every exit
    is unsat."""
    guards = pr.guards if guards is None else guards
    if not facts.admits(hyps + guards):
        return "unknown", None
    fs = hyps + goal
    r, m = checker.check(pr.axioms + guards + fs, ms=ms)
    exits = pr.extra.get("exits")
    if r != "sat" or not exits:
        return r, m
    worst = "unsat"
    for e in exits:
        r, m = checker.check(pr.axioms + guards + fs + list(e.axioms) + list(e.pc) + [z3.Not(e.cond)], ms=ms)
        if r == "sat":
            return r, m
        if r == "unknown":
            worst = r
    return worst, None


def premise(sar: SymArith, P: Params) -> bool:
    """The closed form proves gap ≥ ``check_spacing``; that reads as gap ≥ S_safe only if
    the spacing is at least S_safe — asked of the very term the rule uses."""
    return z3.is_true(z3.simplify(check_spacing(sar, P) >= sar.num(P.S_safe)))


def checked_span(sar: SymArith, P: Params, plan: Plan, lv: VehiclePlan, fv: VehiclePlan, lane: str
                 ) -> tuple[z3.ArithRef, z3.ArithRef | None] | None:
    """The interval on which the plan check decides ``fv`` behind ``lv`` in ``lane``
    (None: it does not check them there).  A pair with a vehicle outside the plan is
    checked until the hand-over only (``safety.traffic_pair``); one of two planned
    vehicles for good (``safety.conditions``)."""
    H = horizon(sar, P, plan) if lv.id not in plan.ids or fv.id not in plan.ids else None
    try:
        return pair_interval(sar, P, plan, lv, fv, lane, H)
    except ValueError:
        return None


def closed_form(checker: Checker, pr: PathResult, facts: Facts, sl: Slices, plan: Plan,
                vehicles: dict[str, VehiclePlan], lane: str, ordered: tuple[str, str], pl: Piece, pf: Piece,
                where: list[z3.BoolRef], t: z3.ArithRef,
                hint: set[str], sar: SymArith, P: Params, room: bool = False) -> tuple[str, None]:
    """When ∃t is too hard: the same fact in closed form (SPEC §3 allows either).

    On one piece pair the gap from the planned follower to its planned leader is one
    quadratic, so ``gap_ge`` (endpoints and vertex) decides it on an interval.  It is
    asked on the interval and at the spacing reference's own check uses for this pair
    (built by the same functions, so z3 sees the same terms as in the guard), and a
    second query shows that every t of the obligation on this piece pair (``where``)
    lies in that interval.
    Both unsat and the spacing ≥ S_safe: proved.  Never a counterexample — a
    closed-form model is no t at which the obligation fails — so anything else is unknown.
    ``room`` (the braking model): the same with ``room_ge``, the closed form of the
    follower's Room_ρ that the plan check's ``room`` conditions use (the room lemma of
    ``verify.core.pair`` carries it to every t).
    """
    if not premise(sar, P):
        return "unknown", None
    lv, fv = vehicles[ordered[0]], vehicles[ordered[1]]
    span = checked_span(sar, P, plan, lv, fv, lane)
    if span is None:
        return "unknown", None
    lo, hi = span
    # By terms, not identity: the shape's memo may hand back the windows built for an
    # equal trajectory of another path, whose pieces are other objects with these terms.
    want = (term_key(pl), term_key(pf))
    window = next(((c0, c1, empty) for wl, wf, c0, c1, empty in windows(sar, lv.traj, fv.traj, lo, hi)
                   if (term_key(wl), term_key(wf)) == want), None)
    if window is None:
        return "unknown", None
    c0, c1, empty = window
    # At the check's own spacing, so that z3 meets the very atoms of the guard.
    L = sar.num(P.types[lv.vtype].length)
    ok = (room_ge(sar, P, pl, pf, L, c0, c1, fv.vtype, lv.vtype, None, check_spacing(sar, P)) if room
          else gap_ge(sar, pl, pf, L, c0, c1, check_spacing(sar, P)))
    outside = z3.Or(t < c0, t > c1) if c1 is not None else t < c0
    g = sl.guards(hint)
    # The window's own check is a conjunct of a guard ¬N ∨ ⋀ᵢ Wᵢ of the path (the plan
    # check ``safety.pair_holds`` has that form): it then holds at every t of ``where`` at
    # which N does — order reasoning, not the quadratics nlsat can spend seconds on
    # (measured: 4 such queries took 17 of shape 80's 26 s).
    nonempty = next((n for n in (entailing(facts, gd, z3.Or(empty, ok)) for gd in g) if n is not None), None)
    first = where + [z3.Not(nonempty)] if nonempty is not None else [z3.Not(z3.Or(empty, ok))]
    for goal, bare in ((first, nonempty is not None), (where + [outside], True)):
        core = sar.axioms + goal
        # Quick tries only: with the guard's own terms this is easy when it works at all.
        # The interval containment is order reasoning over the same terms: first without
        # any definitions at all (fewer hypotheses, so its unsat is as final).
        # Room_ρ's quadratics carry squared speeds: its closed form gets more budget.
        # Short tries of both slices before long ones: nlsat either refutes these at once
        # or runs to its limit, and which slice it refutes at once varies (measured over 8
        # shapes: 20% less solver work than a long try of the first slice first).
        # A slice that answered sat answers sat again, whatever the budget: it is not
        # retried (over the full proof, 2,000 such repeats).  The hinted guards' slice has
        # no 500 ms try any more: in a full profile none of its 1,025 such tries was unsat.
        k = 4 if room else 1
        cg = sl.case_guards() + g
        tries = ([([], 500, False)] if bare else []) + [(g, 100, True), (cg, 100 * k, True),
                                                        (cg, 1_000 * k, True)]
        sat: set[int] = set()
        for gs, ms, ax in tries:
            if id(gs) in sat:
                continue
            r = facts.refute(checker, (sl.axioms_for(core + gs) if ax else []) + gs + sar.axioms, goal, ms=ms)
            if r == "unsat":
                break
            if r == "sat":
                sat.add(id(gs))
        else:
            return "unknown", None
    return "unsat", None


def closed_cover(checker: Checker, facts: Facts, sl: Slices, plan: Plan, vehicles: dict[str, VehiclePlan],
                 lane: str, ordered: tuple[str, str], where: list[z3.BoolRef], t: z3.ArithRef, hint: set[str],
                 sar: SymArith, P: Params, room: bool = False) -> str:
    """``closed_form`` for every piece pair at once, in one query, where the check of every
    window is entailed (``entailing``) by a guard of the path: then every t of ``where``
    (the obligation's interval) must satisfy that guard's N and lie, on each piece pair
    whose pieces hold it, inside that pair's window.  The query is the disjunction of the
    per-pair queries of ``closed_form`` (its two goals joined), so its unsat is theirs.
    Anything but unsat is "unknown": the pairs are then tried one by one."""
    if not premise(sar, P):
        return "unknown"
    lv, fv = vehicles[ordered[0]], vehicles[ordered[1]]
    span = checked_span(sar, P, plan, lv, fv, lane)
    if span is None:
        return "unknown"
    lo, hi = span
    L, s = sar.num(P.types[lv.vtype].length), check_spacing(sar, P)
    g = sl.guards(hint)
    parts = []
    for pl, pf, c0, c1, empty in windows(sar, lv.traj, fv.traj, lo, hi):
        ok = (room_ge(sar, P, pl, pf, L, c0, c1, fv.vtype, lv.vtype, None, s) if room
              else gap_ge(sar, pl, pf, L, c0, c1, s))
        n = next((n for n in (entailing(facts, gd, z3.Or(empty, ok)) for gd in g) if n is not None), None)
        if n is None:
            return "unknown"
        held = [t >= pl.t0, t >= pf.t0] + [t < e for e in (pl.t1, pf.t1) if e is not None]
        outside = z3.Or(t < c0, t > c1) if c1 is not None else t < c0
        parts.append(z3.And(*held, z3.Or(z3.Not(n), outside)))
    goal = where + [z3.Or(*parts)]
    # Order reasoning over the interval terms: bare first, then with the definitions of
    # the fresh variables they mention, then with the case logic's guards (their order).
    for gs, ax in (([], False), ([], True), (sl.case_guards(), True)):
        hyps = (sl.axioms_for(sar.axioms + goal + gs) if ax else []) + gs + sar.axioms
        if facts.refute(checker, hyps, goal, ms=500) == "unsat":
            return "unsat"
    return "unknown"


def conjuncts(e: z3.BoolRef) -> list[z3.BoolRef]:
    """The conjuncts of nested ``And``s (any other formula is its own)."""
    return [c for a in e.children() for c in conjuncts(a)] if z3.is_and(e) else [e]


def entailing(facts: Facts, guard: z3.BoolRef, window: z3.BoolRef) -> z3.BoolRef | None:
    """N if ``guard`` is a fact of the path of the form ¬N ∨ ⋀ᵢ Wᵢ with ``window`` among
    the Wᵢ (syntactically: the same z3 term), so that the window holds wherever N does;
    else None."""
    if guard.get_id() not in facts.ids or not z3.is_or(guard) or guard.num_args() != 2:
        return None
    neg, whole = guard.children()
    if not z3.is_not(neg):
        return None
    ws = facts.conjuncts.get(guard.get_id())
    if ws is None:
        ws = facts.conjuncts[guard.get_id()] = frozenset(c.get_id() for c in conjuncts(whole))
    return neg.arg(0) if window.get_id() in ws else None


def interval_of(chk: Check, t: z3.ArithRef) -> list[z3.BoolRef]:
    """t in a timed check's interval, as ``engine.timed`` states it (t ≥ 0 too)."""
    lo, hi = chk.interval  # type: ignore[misc]
    return [t >= lo, t >= 0] + ([] if hi is None else [t <= hi] if chk.closed else [t < hi])


def instantiated(checker: Checker, sar: SymArith, strong: Check, proved: Finding | None, weak: Check
                 ) -> str:
    """A weaker instance from a stronger one proved on the same path (same terms).

    ``strong`` holds at every t of its interval — its finding ``proved`` says so — so it
    holds at the weak instance's instants: its own free t (timed) or, for an untimed weak
    instance, the instant of an instant-check ``strong`` (lo = hi).  Asked: the weak
    violation together with that instance of ``strong`` is unsat.  With no hypothesis
    of the path at all — the implication is between the two predicates (Room_ρ ⇒ gap ≥
    S_safe; gap.continuous from the merge instant on ⇒ gap.merge) — so unsat is final.
    Anything else is "unknown": the weak instance is then discharged on its own."""
    if proved is None or proved.status != "proved" or strong.interval is None:
        return "unknown"
    if weak.interval is not None:
        # The obligations' own t (``engine.timed``): a free variable here as there, and the
        # terms built at it for the strong instance's proof are built once.
        t = real("t")
        goal = interval_of(weak, t) + [z3.Not(weak.holds(sar, t))]
    elif strong.closed and strong.interval[1] is not None and strong.interval[0].eq(strong.interval[1]):
        t, goal = strong.interval[0], [z3.Not(weak.holds(sar, None))]
    else:
        return "unknown"
    if weak.interval is not None and same_interval(strong, weak) and entails(strong.holds(sar, t),
                                                                            weak.holds(sar, t)):
        # Room_ρ's first conjunct is the gap's own 0 ≤ g − S_safe: the implication is
        # and/or structure over the same terms on the same interval, no query needed
        # (measured: 205 of the 439 instantiation queries of shapes 28, 39, 80 and 12).
        return "unsat"
    premise = z3.Implies(z3.And(*interval_of(strong, t)), strong.holds(sar, t))
    # A short budget: the implication is structural when it holds (a few ms here); a
    # long try would only delay the ordinary search.
    return checker.check(sar.axioms + goal + [premise], short=True)[0]


def same_interval(a: Check, b: Check) -> bool:
    """The two timed checks' intervals are the same terms, with the same closedness."""
    (alo, ahi), (blo, bhi) = a.interval, b.interval  # type: ignore[misc]
    return (alo.eq(blo) and a.closed == b.closed
            and (ahi is None and bhi is None or ahi is not None and bhi is not None and ahi.eq(bhi)))


def entails(s: z3.BoolRef, w: z3.BoolRef) -> bool:
    """s ⇒ w by and/or structure alone (sound, not complete): w is s itself; every
    disjunct of s entails w; s entails every conjunct of w; s entails one disjunct of
    w; or one conjunct of s entails w."""
    if s.eq(w):
        return True
    if z3.is_or(s):
        return all(entails(c, w) for c in s.children())
    if z3.is_and(w):
        return all(entails(s, c) for c in w.children())
    if z3.is_or(w) and any(entails(s, c) for c in w.children()):
        return True
    return z3.is_and(s) and any(entails(c, w) for c in s.children())


def in_domain(shape: Shape, dom: Domain, P: Params, values: dict[str, Fraction]) -> bool:
    """A candidate state must satisfy the domain exactly (its own conditions, over
    exact rationals): a perturbed rounding of a model may have left it."""
    ar = ExactArith()
    return all(domain_conditions(ar, recheck.neighbourhood(shape, values, ar), dom, P))


def finish(controller: str | Controller, shape: Shape, dom: Domain, P: Params, path: tuple[str, ...],
           obligation: str, detail: str, r: str, m: z3.ModelRef | None, states: Iterable[dict[str, Fraction]],
           secs: float, traffic: str = "constant") -> Finding:
    """The status of one obligation instance from the answer ``r`` of its refutation:
    "unsat" is ``proved``; a model is a ``counterexample`` only at one of its candidate
    ``states`` that lies in the domain and that ``recheck.violation`` confirms; the
    rest is ``unknown``."""
    if r == "unsat":
        return Finding(obligation, path, shape, detail, "proved", secs, traffic=traffic)
    if r != "sat" or m is None:
        return Finding(obligation, path, shape, detail, "unknown", secs, note="solver gave up (timeout)",
                       traffic=traffic)
    first = None
    for values in states:
        if not in_domain(shape, dom, P, values):
            continue
        verdict = recheck.violation(controller, shape, values, dom, P, path, obligation, detail, traffic)
        if verdict.confirmed:
            return Finding(obligation, path, shape, detail, "counterexample", secs, values, verdict.margin,
                           verdict.note, traffic)
        first = first or verdict
    note = first.note if first else "no candidate state inside the domain"
    return Finding(obligation, path, shape, detail, "unknown", secs, None, None,
                   f"model not confirmed by exact re-check: {note}", traffic)
