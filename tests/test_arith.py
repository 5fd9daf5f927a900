"""``strategies.arith.MarginArith``: floats that decide only where rounding cannot, and
the domain's use of it (``strategies.domain.decided``) against exact arithmetic at the
domain's boundaries, where the float path must defer to the exact one."""

from __future__ import annotations

import pickle
import random
from dataclasses import replace
from fractions import Fraction as F

import pytest
from mergeproof.strategies.arith import MARGIN, ExactArith, Undecided
from mergeproof.strategies.domain import Domain, mainline_in_domain, ramp_in_domain, state_conditions
from mergeproof.strategies.domain import conditions as domain_conditions
from mergeproof.strategies.params import DEFAULT as P
from mergeproof.strategies.shield import room_distance, room_spacing, spacing_line
from mergeproof.strategies.state import MergeState, Vehicle, gaps, neighbourhood


def test_leaves_compare_exactly_and_computed_ties_are_undecided() -> None:
    assert MARGIN.le(MARGIN.leaf(0.1), MARGIN.num(F(1, 10))) is False  # 0.1 is above 1/10
    assert MARGIN.lt(MARGIN.num(F(1, 10)), MARGIN.leaf(0.1)) is True
    assert MARGIN.le(MARGIN.leaf(float(P.v_max)), MARGIN.num(P.v_max)) == (F(float(P.v_max)) <= P.v_max)
    with pytest.raises(Undecided):
        MARGIN.le(MARGIN.leaf(0.1) + MARGIN.leaf(0.2), MARGIN.leaf(0.3))  # 0.30000000000000004
    assert MARGIN.le(MARGIN.leaf(0.1) + MARGIN.leaf(0.2), MARGIN.leaf(0.31)) is True
    assert MARGIN.lt(MARGIN.leaf(0.4) + MARGIN.leaf(0.2), MARGIN.leaf(0.3)) is False


def exact_verdict(st: MergeState) -> bool:
    """The domain of the whole state over exact arithmetic alone (its definition)."""
    ex = ExactArith()

    def ex_v(v: Vehicle) -> Vehicle:
        return Vehicle(v.id, v.vtype, v.lane, ex.num(F(v.x)), ex.num(F(v.v)))
    xs = MergeState(ex_v(st.R), tuple(map(ex_v, st.outer)), tuple(map(ex_v, st.inner)))
    nbs = [neighbourhood(xs, p) for p in xs.outer] + gaps(xs)
    try:
        return all(state_conditions(ex, xs, P)) and \
            all(all(domain_conditions(ex, nb, Domain(), P)) for nb in nbs)
    except ArithmeticError:
        return False


def test_the_domain_decides_as_exact_arithmetic_on_its_boundaries() -> None:
    """States built on the boundaries the float path cannot decide: speeds at exactly
    float(v_max) and 0, gaps of exactly S_safe in floats (and a rounding step either
    side), bodies at the mainline's start; the verdict is always the exact one."""
    rng = random.Random(5)
    vmax, S = float(P.v_max), float(P.S_safe)
    verdicts = set()
    for _ in range(400):
        x, outer = rng.uniform(-300, 200), []
        for i in range(rng.randint(1, 5)):
            vtype = rng.choice(("CAV", "CAT"))
            v = rng.choice((vmax, 0.0, rng.uniform(0, vmax), vmax + 1e-12))
            outer.append(Vehicle(f"o{i}", vtype, "outer", x, v))
            gap = rng.choice((S, S + 1e-13, S - 1e-13, rng.uniform(S, 60)))
            x -= float(P.types[vtype].length) + gap
        if rng.random() < 0.2:
            outer.append(Vehicle("start", "CAV", "outer", float(P.main_start + P.types["CAV"].length), 10.0))
        R = Vehicle("R", rng.choice(("CAV", "CAT")), "ramp", rng.uniform(-395, 100),
                    rng.choice((0.0, vmax, 10.0)))
        st = MergeState(R, tuple(outer), ())
        got = ramp_in_domain(R, P) and mainline_in_domain(st, P)
        assert got == exact_verdict(st), st
        verdicts.add(got)
    assert verdicts == {True, False}


def test_params_is_a_value_and_its_line_is_room_distance() -> None:
    """``Params`` hashes by value (also after pickling into a worker), so the memoised
    ``spacing_line`` of an equal copy is the same and of a changed one is new; the
    memoised ``room_spacing`` is still the chord its docstring claims: S_safe + D_ρ(v, v)
    at both ends of [0, v_max] and above it in between (``room_distance``)."""
    Q = pickle.loads(pickle.dumps(P))
    assert Q == P and hash(Q) == hash(P) and spacing_line(Q, "CAT", "CAV") == spacing_line(P, "CAT", "CAV")
    R = replace(P, S_safe=F(2))
    assert hash(R) != hash(P)
    assert spacing_line(R, "CAV", "CAV")[0] == spacing_line(P, "CAV", "CAV")[0] + 2 - P.S_safe
    ex = ExactArith()
    for fol, lead in (("CAT", "CAV"), ("CAV", "CAT"), ("CAV", "CAV")):
        for k in range(11):
            u = ex.num(P.v_max * F(k, 10))
            chord = room_spacing(ex, P, fol, lead, u)
            curve = ex.num(P.S_safe) + room_distance(ex, P, fol, lead, u, u)
            assert ex.le(curve, chord) and (0 < k < 10 or ex.le(chord, curve)), (fol, lead, k)
