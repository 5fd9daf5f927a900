"""The domain holds R at rest, R at any speed up to v_max, and a mainline at rest (SPEC §3
"every decision that runs"); ``reference`` is defined there (Ref-15).

Each state is run over floats and exact rationals; ``reference`` must give a plan or
``fallback`` without an exception, the two arithmetics must agree, and an adopted plan
must pass the plan check exactly.  ``paper`` stays as printed: its Eq (19) / Eq (3)
divisions by a speed 0 are findings (an infeasible plan naming the equation).
"""

from __future__ import annotations

from fractions import Fraction as F

import pytest
from mergeproof.strategies.accept import wait_at
from mergeproof.strategies.arith import FLOAT, ExactArith
from mergeproof.strategies.controllers import fallback, plan
from mergeproof.strategies.domain import Domain, in_domain
from mergeproof.strategies.params import DEFAULT as P
from mergeproof.strategies.safety import failing
from mergeproof.strategies.state import MergeState, Vehicle, candidates, reaches, scored

EX = ExactArith()
Spec = tuple[str, float, float]  # (type, x, v)


def state(R: Spec, outer: tuple[Spec, ...], inner: tuple[Spec, ...] = (), exact: bool = False) -> MergeState:
    num = (lambda v: EX.num(F(str(v)))) if exact else float

    def row(lane: str, specs: tuple[Spec, ...]) -> tuple[Vehicle, ...]:
        return tuple(Vehicle(f"{lane[0]}{i}", t, lane, num(x), num(v)) for i, (t, x, v) in enumerate(specs))

    R_ = Vehicle("R", R[0], "ramp", num(R[1]), num(R[2]))
    return MergeState(R_, row("outer", outer), row("inner", inner))


def both(R: Spec, outer: tuple[Spec, ...], inner: tuple[Spec, ...] = (), controller: str = "reference"):  # noqa: ANN201
    """The decision over floats and exactly, which must agree (path and p)."""
    pf = plan(state(R, outer, inner), controller, P, FLOAT)
    pe = plan(state(R, outer, inner, exact=True), controller, P, EX)
    assert (pf.path, pf.coop, pf.feasible) == (pe.path, pe.coop, pe.feasible)
    return pe


def test_domain_ranges_are_the_spec_ones() -> None:
    dom = Domain()
    assert dom.R_x == (P.ramp_start + 5, P.L_b) and dom.R_v == (0, P.v_max) and dom.main_v == (0, P.v_max)
    text = dom.describe()["ranges"]
    assert "at rest included" in text and "-400.0" in text and "Ref-15" in text


TRAFFIC = [
    (("CAV", -60, 22), ("CAV", -120, 22)),
    (("CAT", -20, 25), ("CAV", -90, 18), ("CAT", -160, 27)),
    (("CAV", -150, 0), ("CAV", -200, 10)),
]


@pytest.mark.parametrize("rtype", ["CAV", "CAT"])
@pytest.mark.parametrize("x", [-393, -150, -0.5])
@pytest.mark.parametrize("outer", TRAFFIC)
def test_r_at_rest_on_the_ramp_waits_or_takes_a_gap(rtype: str, x: float, outer: tuple[Spec, ...]) -> None:
    """No cooperative case plans R at rest upstream (Eq (19), Ref-15); gap.accept may,
    starting R off at once (Ref-18), where a gap passes every check."""
    R = (rtype, x, 0.0)
    assert in_domain(state(R, outer))
    pl = both(R, outer, (("CAV", -100, 20),))
    assert pl.path in (("fallback",), ("gap.accept",)) and pl.feasible and pl.coop is None
    assert failing(EX, P, pl) == []
    if pl.path == ("gap.accept",):
        assert pl.vehicles[0].traj.at(EX, EX.num(F(1, 10)))[1].lo > 0  # speeds up from t = 0
    # paper divides by v_0 = 0 in Eq (19) (or first by a p at rest in Eq (3)): no
    # exception, an infeasible plan naming the equation
    pp = both(R, outer, (), "paper")
    assert not pp.feasible and pp.note in ("division by zero in Eq (19)", "division by zero in Eq (3)")


#: R at rest on the acceleration lane: t_r^normal = 0 and R accelerates from rest.
AT_REST_ON_LANE = [
    (("CAT", 5, 0), (("CAV", -88, 18),), (), ("lc.direct", "gap.no_leader")),
    (("CAV", 5, 0), (("CAV", -90, 20),), (), ("cav.ramp_adjust",)),
    (("CAT", 10, 0), (("CAT", -40, 20), ("CAT", -80, 18)), (), ("catcat.ramp_adjust",)),
    (("CAT", 0, 0), (("CAV", -120, 18),), (("CAV", -117, 24),), ("lc.front_speeds", "gap.no_leader")),
    (("CAT", 50, 0), (("CAV", -60, 22), ("CAV", -120, 22)), (), ("fallback",)),
    (("CAT", P.L_b, 0), (("CAV", -60, 22),), (), ("fallback",)),
]


@pytest.mark.parametrize("R, outer, inner, path", AT_REST_ON_LANE)
def test_r_at_rest_on_the_acceleration_lane_plans_or_falls_back(R: Spec, outer: tuple, inner: tuple,
                                                                path: tuple[str, ...]) -> None:
    assert in_domain(state(R, outer, inner))
    pl = both(R, outer, inner)
    assert pl.path == path and pl.feasible
    assert failing(EX, P, pl) == []
    if path != ("fallback",):
        vp = pl.vehicle("R")
        a0 = [a for t, a in vp.traj.segments if t.hi == 0][-1]  # the acceleration from t = 0 on
        assert vp.traj.v0.hi == 0 and a0.lo > 0  # from rest, accelerating at once (t_r^normal = 0)
        assert pl.v_merge.lo >= P.v_min and 0 <= pl.merge_x.lo <= P.L_b


def test_fallback_of_r_at_rest_rolls_on_to_its_wait_point() -> None:
    # Before the wait point R at rest rolls on at the comfortable rate, no faster than
    # v_ramp, and rests exactly there; past it, it stays where it is.
    stop = wait_at(P, "CAT")
    for x in (F(-400), F(-30), F(0), F(150), P.L_b):
        pl = fallback(EX, P, Vehicle("R", "CAT", "ramp", EX.num(x), EX.num(0)))
        ps = pl.vehicle("R").traj.pieces(EX)
        assert pl.path == ("fallback",) and failing(EX, P, pl) == []
        assert ps[-1].v.lo == ps[-1].v.hi == 0 and ps[-1].a.lo == 0
        if x < stop:
            assert ps[-1].x.lo == ps[-1].x.hi == stop
            assert max(pc.v.hi for pc in ps) <= P.v_ramp and max(pc.a.hi for pc in ps) == P.fallback_decel
        else:
            assert all(pc.v.hi == 0 for pc in ps) and ps[-1].x.lo == x


def test_mainline_at_rest() -> None:
    # p at rest cannot change lanes "before S_p / v_p" (Eq 3): reference tries the next
    # candidate (the moving o1), paper divides by 0
    outer = (("CAV", -40, 0), ("CAV", -150, 22))
    R = ("CAT", -100, 15)
    assert in_domain(state(R, outer))
    pl = both(R, outer)
    assert pl.coop != "o0" and failing(EX, P, pl) == []
    # p at rest is no candidate reference can use, but R can merge in front of it at
    # x = 0 (gap.accept: the stopped vehicle 40 m behind R's merge point)
    only = (("CAV", -40, 0),)
    pl = both(R, only)
    assert pl.path == ("gap.accept",) and failing(EX, P, pl) == []
    pp = both(R, only, (), "paper")
    assert not pp.feasible and "Eq (3)" in pp.note
    # a whole mainline at rest, both lanes, right behind R's merge point: defined; R merges
    # ahead of it; with a short jam beside the acceleration lane, R passes it on the lane
    # and merges ahead of it (gap.accept's overtake); beside the whole lane: fallback
    jam = (("CAV", -10, 0), ("CAT", -30, 0), ("CAV", -50, 0))
    assert in_domain(state(R, jam, (("CAV", -20, 0),)))
    assert both(R, jam, (("CAV", -20, 0),)).path == ("gap.accept",)
    beside = (("CAV", 60, 0), ("CAT", 40, 0), ("CAV", 20, 0))
    assert in_domain(state(R, beside, (("CAV", 50, 0),)))
    pl = both(R, beside, (("CAV", 50, 0),))
    assert pl.path == ("gap.accept",) and failing(EX, P, pl) == []
    assert EX.le(EX.num(60 + P.types["CAT"].length + P.S_safe), pl.merge_x)
    along = (("CAV", 180, 0), ("CAV", 140, 0), ("CAV", 100, 0), ("CAT", 60, 0), ("CAV", 20, 0))
    assert in_domain(state(R, along, (("CAV", 50, 0),)))
    assert both(R, along, (("CAV", 50, 0),)).path == ("fallback",)


def test_r_fast_on_the_ramp_is_inside() -> None:
    # R on the ramp above v_ramp, up to v_max: inside, decided without an exception (the
    # float nearest v_max = 250/9 m/s lies above it, so 0.01 below)
    for v in (P.v_ramp + 1, P.v_max - F(1, 100)):
        R = ("CAV", -300, float(v))
        assert in_domain(state(R, TRAFFIC[0]))
        assert both(R, TRAFFIC[0]).feasible


def test_candidates_rank_vehicles_at_rest_last() -> None:
    st = state(("CAT", -32, 16), (("CAV", -56, 0), ("CAV", -56.5, 22), ("CAV", -100, 22)), exact=True)
    assert [v.id for v in candidates(EX, P, st)] == ["o1", "o2", "o0"]
    assert not scored(EX, st.R, st.outer[0]) and scored(EX, st.R, st.outer[1])
    # R at rest upstream: nobody can be scored, the order is by position (ahead first)
    st = state(("CAT", -32, 0), (("CAV", -100, 22), ("CAV", -56, 22)), exact=True)
    assert not reaches(EX, st.R)
    assert [v.id for v in candidates(EX, P, st)] == ["o1", "o0"]
    assert reaches(EX, state(("CAT", 0, 0), ()).R)


def test_outside_the_domain() -> None:
    # R's body not on the ramp, faster than v_max, or unable to stop before L_b: outside
    assert in_domain(state(("CAV", -395, 0), TRAFFIC[0])) and in_domain(state(("CAT", -393, 0), TRAFFIC[0]))
    assert not in_domain(state(("CAV", -395.5, 10), TRAFFIC[0]))
    assert not in_domain(state(("CAT", -394, 10), TRAFFIC[0]))
    assert not in_domain(state(("CAV", -100, float(P.v_max) + 0.01), TRAFFIC[0]))
    assert not in_domain(state(("CAV", 190, 20), TRAFFIC[0]))


def test_in_domain_is_every_neighbourhood_plan_may_try_inside_the_domain() -> None:
    """``in_domain`` (asked in two parts by the experiment) against its definition: the
    whole-state conditions and the domain of every neighbourhood of every candidate and
    every gap try, R included in each (``strategies.domain.conditions``, as the proofs)."""
    import random

    from mergeproof.strategies.domain import conditions, mainline_in_domain, ramp_in_domain, state_conditions
    from mergeproof.strategies.state import gaps, neighbourhood
    rng = random.Random(11)
    seen = set()
    ex = ExactArith()
    for _ in range(300):
        def veh(vid: str, vtype: str, lane: str, x: float, v: float) -> Vehicle:
            return Vehicle(vid, vtype, lane, ex.num(F(x)), ex.num(F(v)))
        R = Vehicle("R", rng.choice(("CAV", "CAT")), "ramp", rng.uniform(-400, 210), rng.uniform(-1, 30))
        outer = tuple(Vehicle(f"o{i}", rng.choice(("CAV", "CAT")), "outer", rng.uniform(-400, 300),
                              rng.uniform(-1, 30)) for i in range(rng.randint(0, 4)))
        inner = tuple(Vehicle(f"i{i}", "CAV", "inner", rng.uniform(-400, 300), rng.uniform(0, 28))
                      for i in range(rng.randint(0, 2)))
        st = MergeState(R, outer, inner)
        xs = MergeState(*(veh(v.id, v.vtype, v.lane, v.x, v.v) for v in (R,)),
                        tuple(veh(v.id, v.vtype, v.lane, v.x, v.v) for v in outer),
                        tuple(veh(v.id, v.vtype, v.lane, v.x, v.v) for v in inner))
        nbs = [neighbourhood(xs, p) for p in xs.outer] + gaps(xs)
        try:
            want = all(state_conditions(ex, xs, P)) and \
                all(all(conditions(ex, nb, Domain(), P)) for nb in nbs)
        except ArithmeticError:
            want = False
        got = in_domain(st, P)
        assert got == want
        assert got == (ramp_in_domain(R, P) and mainline_in_domain(st, P))
        seen.add((got, ramp_in_domain(R, P)))
    assert len(seen) >= 3  # inside; R outside; R inside but the mainline outside
