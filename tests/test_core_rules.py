"""The proof rules say no: wrong inputs fed to the status-minting code are refused.

Real z3 queries throughout (nothing mocked): an ``unknown`` made by a tiny resource
limit stays unknown; a query assuming something that is not the path's is refused;
the fallback rule does not read an exit z3 gave up on as refuted; the closed form
does not prove a gap against a spacing below S_safe; a model the exact re-check does
not confirm (another path, no plan, no violating instant) is not a counterexample.

Each test takes no fixture: ``tests/test_core_mutants.py`` calls them with verifier
mutants applied and expects one of them to fail.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace
from fractions import Fraction as F

import z3
from mergeproof.strategies.kinematics import Trajectory, gaps_hold
from mergeproof.strategies.params import DEFAULT, Params
from mergeproof.strategies.plan import Plan, VehiclePlan
from mergeproof.strategies.safety import pair_holds
from mergeproof.verify.core import rules
from mergeproof.verify.core.domain import Domain, shapes
from mergeproof.verify.core.engine import state_names
from mergeproof.verify.core.obligations import Check
from mergeproof.verify.core.recheck import violation
from mergeproof.verify.core.symbolic import Exit, PathResult, SideCondition, SymArith
from mergeproof.verify.search import Slicer, Solver, candidates

SHAPE = shapes()[0]  # R a CAV, p a CAV, nobody else
#: reference merges R behind p (cav.ramp_adjust) here and keeps every obligation.
MERGES = {"R.x": F(-200), "R.v": F(15), "p.x": F(-100), "p.v": F(25)}
#: reference falls back here; paper merges and overruns the acceleration lane.
FALLS_BACK = {"R.x": F(-200), "R.v": F(15), "p.x": F(-300), "p.v": F(20)}
#: paper divides by zero in Eq (24) here (v_p = v_0): it has no plan.
NO_PLAN = {"R.x": F(-200), "R.v": F(50, 3), "p.x": F(-300), "p.v": F(50, 3)}
LANE_END = "0 <= x_merge <= L_b"


def hard() -> list[z3.BoolRef]:
    """A satisfiable nonlinear query z3 needs ~140k resource units for."""
    x, y, z = z3.Reals("x y z")
    return [x * x * x + y * y * y == 9 * z * z * z, x > 0, y > 0, z > 0, x * y * z > 3, x + y < 5 * z]


def bare_path(value: object = None, guards: list[z3.BoolRef] | None = None, exits: list[Exit] | None = None
              ) -> PathResult:
    pr = PathResult([], list(guards or []), [f"g{i}" for i in range(len(guards or []))], [], [], value)
    if exits:
        pr.extra["exits"] = exits
    return pr


def model_of(values: dict[str, F]) -> z3.ModelRef:
    s = z3.Solver()
    s.add(*[z3.Real(n) == z3.RealVal(str(v)) for n, v in values.items()])
    assert s.check() == z3.sat
    return s.model()


def finish(controller: str, values: dict[str, F], path: tuple[str, ...], obligation: str, detail: str,
           r: str, m: z3.ModelRef | None) -> rules.Finding:
    states = candidates(m, state_names(SHAPE)) if m is not None else ()
    return rules.finish(controller, SHAPE, Domain(), DEFAULT, path, obligation, detail, r, m, states, 0.0)


# --------------------------------------------------------------------------------------
# only unsat is proved


def test_unknown_stays_unknown() -> None:
    q = hard()
    assert rules.ask([], q, rlimit=10**7, timeout_ms=60_000)[0] == "sat"  # a real question
    r, m = rules.ask([], q, rlimit=5_000, timeout_ms=60_000)
    assert (r, m) == ("unknown", None)
    # through the search's solver and the whole-path rule, at a limit it gives up at
    solver = Solver([])
    assert solver.check(q, ms=5) == ("unknown", None)
    pr = bare_path()
    r2, m2 = rules.full(solver, pr, rules.Facts(pr, []), [], q, ms=5)
    assert r2 == "unknown"
    f = finish("reference", MERGES, ("cav.ramp_adjust",), "lane.end", LANE_END, r2, m2)
    assert f.status == "unknown" and f.values is None
    assert finish("reference", MERGES, ("cav.ramp_adjust",), "lane.end", LANE_END, "unsat", None
                  ).status == "proved"


def test_refute_refuses_foreign_hypotheses() -> None:
    x = z3.Real("x")
    pr = bare_path(guards=[x > 5])
    facts = rules.Facts(pr, [])
    solver = Solver([])
    assert facts.refute(solver, [x > 5], [x < 3]) == "unsat"  # the path's own guard: a proof
    assert facts.refute(solver, [], [x < 3]) == "sat"  # a slice without it: no proof
    # Assumptions the path does not make refute anything: refused, and never cached.
    assert facts.refute(solver, [z3.BoolVal(False)], [x < 3]) == "unknown"
    assert facts.refute(solver, [x > 100], [x < 50]) == "unknown"
    assert rules.full(solver, pr, facts, [x > 100], [x < 50]) == ("unknown", None)
    assert rules.full(solver, pr, facts, [], [x < 3])[0] == "unsat"
    # A side condition is assumed by the other obligations, never by ``defined`` itself.
    pr.side.append(SideCondition("division by zero", "(0)", (), x != 7))
    assert rules.Facts(pr, []).refute(solver, [x != 7], [x == 7]) == "unsat"
    assert rules.Facts(pr, [], side=False).refute(solver, [x != 7], [x == 7]) == "unknown"


def test_fallback_rule() -> None:
    """A violation on the fallback plan (explored over the whole domain) counts only at
    a state that falls back: where one of the exits' checks fails."""
    x = z3.Real("x")
    solver = Solver([])

    def rule(*conds: z3.BoolRef, ms: int = 500) -> str:
        # A budget large enough that the wall-clock guard (3 x ms) never decides the easy
        # queries on a loaded machine; the hard one gets a tiny one, so z3 gives up on it.
        pr = bare_path(exits=[Exit(f"ref.e{i}", (), (), c) for i, c in enumerate(conds)])
        return rules.full(solver, pr, rules.Facts(pr, []), [], [x > 0], ms=ms)[0]

    assert rule(x > -1) == "unsat"  # every violating state passes the check: none falls back
    assert rule(x > -1, x < 1) == "sat"  # x >= 1 fails the second check
    assert rule(x > -1, z3.Not(z3.And(*hard())), ms=5) == "unknown"  # z3 gave up on an exit


def test_instantiated_needs_a_proof_that_implies() -> None:
    """A weaker instance follows from a stronger one only if the stronger one was proved,
    covers the weak instant and really implies it.  The gap here is 20 − t."""
    sar = SymArith([])
    solver = Solver([])

    def at_least(s: int) -> Callable[[object, z3.ArithRef | None], z3.BoolRef]:
        return lambda _a, t: z3.RealVal(s) <= 20 - t

    strong = Check("gap.continuous", "outer:a~b", at_least(5), interval=(z3.RealVal(0), z3.RealVal(10)),
                   pair=("a", "b"))

    def instant(s: int, at: int, traffic: str = "braking") -> Check:
        return Check("gap.merge", "outer:a~b", at_least(s), interval=(z3.RealVal(at), z3.RealVal(at)),
                     pair=("a", "b"), traffic=traffic, closed=True)

    def found(status: str) -> rules.Finding:
        return rules.Finding("gap.continuous", ("cav.ramp_adjust",), SHAPE, "outer:a~b", status, 0.0)

    proved = found("proved")
    assert rules.instantiated(solver, sar, strong, proved, instant(3, 4)) == "unsat"  # 16 >= 3
    assert rules.instantiated(solver, sar, strong, found("unknown"), instant(3, 4)) == "unknown"
    assert rules.instantiated(solver, sar, strong, None, instant(3, 4)) == "unknown"
    assert rules.instantiated(solver, sar, strong, proved, instant(18, 4)) == "sat"  # stronger than it
    assert rules.instantiated(solver, sar, strong, proved, instant(5, 16)) == "sat"  # after its interval
    # an untimed instance from an instant check (its instant), and not from an interval
    point = instant(5, 4)
    untimed = Check("gap.merge", "a~b", lambda _a, _t: z3.RealVal(4) <= 20 - z3.RealVal(4), pair=("a", "b"))
    assert rules.instantiated(solver, sar, point, proved, untimed) == "unsat"
    assert rules.instantiated(solver, sar, strong, proved, untimed) == "unknown"


def test_entails_is_and_or_reasoning_only() -> None:
    """``rules.entails`` reads an implication off and/or structure: Room_ρ's form
    (0 ≤ g − S ∧ D ≤ g − S, either order) entails apart's (0 ≤ g − S, either order), not
    the other way; a disjunction entails only what each of its disjuncts does.  And
    ``instantiated`` takes such an implication without a query only on the same interval."""
    a, b, c, d = (z3.Bool(n) for n in "abcd")
    assert rules.entails(z3.Or(z3.And(a, b), z3.And(c, d)), z3.Or(a, c))
    assert not rules.entails(z3.Or(a, c), z3.Or(z3.And(a, b), z3.And(c, d)))
    assert rules.entails(z3.And(a, b), a) and not rules.entails(a, z3.And(a, b))
    assert not rules.entails(z3.Or(a, b), a)
    sar = SymArith([])
    gap = lambda t: 20 - t  # noqa: E731 - the gap of the two checks
    strong = Check("gap.continuous", "outer:a~b", lambda _a, t: z3.And(0 <= gap(t), 2 <= gap(t)),
                   interval=(z3.RealVal(0), z3.RealVal(10)), pair=("a", "b"), traffic="braking")
    proved = rules.Finding("gap.continuous", ("cav.ramp_adjust",), SHAPE, "outer:a~b", "proved", 0.0)

    def weak(hi: int) -> Check:
        return Check("gap.continuous", "outer:a~b", lambda _a, t: 0 <= gap(t),
                     interval=(z3.RealVal(0), z3.RealVal(hi)), pair=("a", "b"))

    assert rules.instantiated(Solver([]), sar, strong, proved, weak(10)) == "unsat"
    assert rules.instantiated(Solver([]), sar, strong, proved, weak(30)) == "sat"  # 20 - 25 < 0


def test_closed_form_asserts_its_premise() -> None:
    """The closed form proves gap >= check_spacing.  With a spacing below S_safe (a
    negative plan margin) that is no proof of gap >= S_safe: refused, even where the
    spacing itself holds.  CAT leader (7 m) 1 m ahead of a CAV follower."""
    sar = SymArith([])

    def closed(gap: int, P: Params) -> str:
        lead = VehiclePlan("p", "CAT", "outer", Trajectory.constant(sar, sar.num(20), sar.num(20)))
        follow = VehiclePlan("pp1", "CAV", "outer", Trajectory.constant(sar, sar.num(13 - gap), sar.num(20)))
        plan = Plan("reference", ("x",), True, (lead, follow), order={"outer": ("p", "pp1")})
        pr = bare_path(plan)
        solver = Solver([])
        t = z3.Real("t")
        (pl,), (pf,) = lead.traj.pieces(sar), follow.traj.pieces(sar)
        return rules.closed_form(solver, pr, rules.Facts(pr, sar.axioms), Slicer(pr, solver.consts), plan,
                                 {"p": lead, "pp1": follow}, "outer", ("p", "pp1"), pl, pf, [t >= 0], t,
                                 set(), sar, P)[0]

    low = replace(DEFAULT, plan_margin=F(-1))  # check spacing S_safe - 1/2 = 0.74 m
    assert not rules.premise(sar, low) and rules.premise(sar, DEFAULT)
    assert closed(1, low) == "unknown"  # 0.74 <= gap 1 < S_safe: no proof
    assert closed(2, DEFAULT) == "unsat"  # gap 2 >= spacing 1.265 >= S_safe: proved
    assert closed(1, DEFAULT) == "unknown"


def test_closed_cover_needs_the_plan_check_itself() -> None:
    """The one-query closed form of all piece pairs rests on a guard of the path of the
    form ¬N ∨ ⋀ Wᵢ whose conjuncts are the very window checks at the check spacing.
    A guard that is not the path's, one that checks the pair at another spacing, or a
    spacing below S_safe: refused.  Two planned CAVs at 20 m/s, positions free."""
    sar = SymArith([])
    lead = VehiclePlan("p", "CAV", "outer", Trajectory.constant(sar, z3.Real("p.x"), sar.num(20)))
    follow = VehiclePlan("pp1", "CAV", "outer", Trajectory.constant(sar, z3.Real("pp1.x"), sar.num(20)))
    plan = Plan("reference", ("x",), True, (lead, follow), order={"outer": ("p", "pp1")})
    label = "ref.plan.gap:outer:pp1->p"
    t = z3.Real("t")
    L = sar.num(DEFAULT.types["CAV"].length)

    def cover(guard: z3.BoolRef, P: Params = DEFAULT) -> str:
        pr = PathResult([], [guard], [label], [], [], plan)
        solver = Solver([])
        return rules.closed_cover(solver, rules.Facts(pr, sar.axioms), Slicer(pr, solver.consts), plan,
                                  {"p": lead, "pp1": follow}, "outer", ("p", "pp1"), [t >= 0], t, {label},
                                  sar, P)

    check = pair_holds(sar, DEFAULT, plan, lead, follow, "outer", None)
    assert cover(check) == "unsat"
    # the same form, checked at spacing 0: no window check of the rule is among its conjuncts
    weak = z3.Or(z3.Not(sar.le(sar.num(0), sar.num(0))),
                 gaps_hold(sar, lead.traj, follow.traj, L, sar.num(0), None, sar.num(0)))
    assert cover(weak) == "unknown"
    low = replace(DEFAULT, plan_margin=F(-1))  # check spacing below S_safe
    assert cover(pair_holds(sar, low, plan, lead, follow, "outer", None), low) == "unknown"
    # entailing reads only a guard of the path
    window = check.arg(1).children()[0] if z3.is_and(check.arg(1)) else check.arg(1)
    assert rules.entailing(rules.Facts(bare_path(plan), []), check, window) is None
    assert rules.entailing(rules.Facts(bare_path(plan, [check]), []), check, window) is not None


# --------------------------------------------------------------------------------------
# a model is a counterexample only when the exact re-check confirms it


def test_recheck_refuses_another_path() -> None:
    v = violation("reference", SHAPE, FALLS_BACK, Domain(), DEFAULT, ("cav.ramp_adjust",), "lane.end",
                  LANE_END)
    assert not v.confirmed and "takes path ['fallback']" in v.note


def test_recheck_refuses_a_state_without_plan() -> None:
    v = violation("paper", SHAPE, NO_PLAN, Domain(), DEFAULT, ("cav.ramp_adjust",), "lane.end", LANE_END)
    assert not v.confirmed and v.note.startswith("no plan")


def test_recheck_refuses_without_violating_instant() -> None:
    for t in (None, F(3)):  # with and without the solver's own instant
        values = dict(MERGES, **({"t": t} if t is not None else {}))
        v = violation("reference", SHAPE, values, Domain(), DEFAULT, ("cav.ramp_adjust",), "gap.continuous",
                      "outer:p~R")
        assert not v.confirmed and v.note == "no violating instant found exactly"


def test_recheck_confirms_a_real_violation() -> None:
    """The control: paper really overruns the acceleration lane at FALLS_BACK."""
    v = violation("paper", SHAPE, FALLS_BACK, Domain(), DEFAULT, ("cav.ramp_adjust",), "lane.end", LANE_END)
    assert v.confirmed
    f = finish("paper", FALLS_BACK, ("cav.ramp_adjust",), "lane.end", LANE_END, "sat", model_of(FALLS_BACK))
    assert f.status == "counterexample" and f.values is not None


def test_finish_refuses_an_unconfirmed_model() -> None:
    m = model_of(MERGES)
    f = finish("reference", MERGES, ("cav.ramp_adjust",), "lane.end", LANE_END, "sat", m)
    assert f.status == "unknown" and f.values is None and "not confirmed" in f.note
    f = finish("reference", MERGES, ("fallback",), "lane.end", "R rests before L_b", "sat", m)
    assert f.status == "unknown" and "takes path" in f.note
    outside = dict(MERGES, **{"R.x": F(-500)})  # R upstream of the ramp: outside the domain
    f = finish("paper", outside, ("cav.ramp_adjust",), "lane.end", LANE_END, "sat", model_of(outside))
    assert f.status == "unknown"


def test_recheck_finds_a_violation_whose_worst_instant_is_the_open_end() -> None:
    """p held at 7 m/s closes on pm1 at 6 m/s (paper, cav.ramp_adjust): Room_ρ fails from
    t ≈ 3.9 s on, and is worst at the check's open end t = 12 s.  Without the solver's t
    (a scenario file) the re-check must still find a violating instant inside."""
    values = {"pm1.x": F(62, 5), "pm1.v": F(6), "p.x": F(-13, 50), "p.v": F(7), "R.x": F(-8), "R.v": F(8)}
    shape = shapes()[45]  # R=CAV p=CAV p-1=CAV
    v = violation("paper", shape, values, Domain(), DEFAULT, ("cav.ramp_adjust",), "gap.continuous",
                  "outer:p~pm1", "braking")
    assert v.confirmed and "Room_rho short" in v.note, v.note
    t = float(v.note.rpartition("t = ")[2].split()[0])
    assert 3.9 <= t < 12.0


def test_a_shared_memo_refuses_a_build_that_branches_or_makes_a_fresh_variable() -> None:
    """A build handed back to another arithmetic of the shape must carry nothing of its own:
    a recorded branch or a fresh variable (whose axioms stay behind) is refused."""
    memo: dict = {}
    x = z3.Real("x")
    SymArith([], memo=memo).cached(("plain", x), lambda: x + 1)
    assert SymArith([], memo=memo).cached(("plain", x), lambda: x + 2).eq(x + 1)  # the first build
    builds = (("branch", lambda ar: ar.decide(x > 0, "b")), ("fresh", lambda ar: ar.div(1, x, "1")))
    for name, build in builds:
        ar = SymArith([], memo=memo)
        try:
            ar.cached((name, x), lambda ar=ar, build=build: build(ar))
        except RuntimeError:
            continue
        raise AssertionError(f"a {name} build was cached")
