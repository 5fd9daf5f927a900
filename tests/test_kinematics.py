"""Exact kinematics (strategies.kinematics) and the interval arithmetic behind it.

Hand-computed values are checked with exact rationals (ExactArith: every value without
a square root is a point interval, so equality is exact); the properties compare the
closed-form minimum with sampled gaps, over floats and exactly.
"""

from __future__ import annotations

from fractions import Fraction as F

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from mergeproof.strategies.arith import FLOAT, ExactArith, Interval, Undecided, Undefined
from mergeproof.strategies.kinematics import Trajectory, gap_ge, gaps_hold, min_gap

EX = ExactArith()
V_MAX = F(250, 9)  # 100 km/h


def n(x: int | F | str) -> Interval:
    return EX.num(F(x))


def traj(x0, v0, segs, ar=EX) -> Trajectory:
    return Trajectory(ar.num(F(x0)), ar.num(F(v0)), tuple((ar.num(F(t)), ar.num(F(a))) for t, a in segs))


def pt(v: Interval) -> F:
    """The exact value of a point interval (fails on an enclosure)."""
    assert isinstance(v, Interval) and v.point, v
    return v.lo


# --------------------------------------------------------------------------------------
# positions and speeds


ACC_BRAKE_HOLD = ((0, 2), (3, -1), (5, 0))  # x0 = 0, v0 = 10


@pytest.mark.parametrize(
    "t, x, v",
    [
        (F(0), F(0), F(10)),
        (F(3, 2), F(69, 4), F(13)),  # 15 + 2.25
        (F(3), F(39), F(16)),  # breakpoint: 30 + 9
        (F(4), F(109, 2), F(15)),  # 39 + 16 − 1/2
        (F(5), F(69), F(14)),  # breakpoint: 39 + 32 − 2
        (F(7), F(97), F(14)),  # hold: 69 + 28
    ],
)
def test_position_speed_inside_and_at_breakpoints(t: F, x: F, v: F) -> None:
    tr = traj(0, 10, ACC_BRAKE_HOLD)
    assert pt(tr.position(EX, n(t))) == x
    assert pt(tr.speed(EX, n(t))) == v


def test_pieces_carry_state_across_breakpoints() -> None:
    ps = traj(0, 10, ACC_BRAKE_HOLD).pieces(EX)
    assert [(pt(p.t0), pt(p.x), pt(p.v), pt(p.a)) for p in ps] == [
        (0, 0, 10, 2), (3, 39, 16, -1), (5, 69, 14, 0)]
    assert ps[-1].t1 is None
    # continuity: the end of each piece is the start of the next
    for a, b in zip(ps, ps[1:], strict=False):
        assert pt(a.position(EX, a.t1)) == pt(b.x) and pt(a.speed(EX, a.t1)) == pt(b.v)


def test_float_agrees_with_exact() -> None:
    tr_f, tr_e = traj(0, 10, ACC_BRAKE_HOLD, FLOAT), traj(0, 10, ACC_BRAKE_HOLD)
    for t in (0.0, 1.25, 3.0, 4.5, 9.0):
        assert tr_f.position(FLOAT, t) == pytest.approx(float(pt(tr_e.position(EX, n(F(str(t)))))), abs=1e-12)


# --------------------------------------------------------------------------------------
# clamped: the physical motion


def test_clamped_stops_at_zero() -> None:
    c = traj(0, 4, ((0, -2),)).clamped(EX, n(V_MAX))  # stops at t = 2 after 4 m
    assert [(pt(t), pt(a)) for t, a in c.segments] == [(0, -2), (2, 0)]
    assert pt(c.position(EX, n(10))) == 4
    assert pt(c.speed(EX, n(10))) == 0
    # the unclamped motion would reverse
    assert pt(traj(0, 4, ((0, -2),)).speed(EX, n(10))) == -16


def test_clamped_holds_at_v_max() -> None:
    c = traj(0, 26, ((0, 1),)).clamped(EX, n(V_MAX))
    t_hit = V_MAX - 26  # 16/9 s
    assert [(pt(t), pt(a)) for t, a in c.segments] == [(0, 1), (t_hit, 0)]
    x_hit = 26 * t_hit + t_hit * t_hit / 2
    assert pt(c.position(EX, n(10))) == x_hit + V_MAX * (10 - t_hit)
    assert pt(c.speed(EX, n(10))) == V_MAX


def test_clamped_at_rest_stays_at_rest_and_later_segments_resume() -> None:
    # at rest and braking: held; then accelerating again from rest
    c = traj(5, 0, ((0, -1), (2, 1), (4, 0))).clamped(EX, n(V_MAX))
    assert pt(c.position(EX, n(2))) == 5
    assert pt(c.speed(EX, n(3))) == 1
    assert pt(c.position(EX, n(6))) == 5 + 2 + 2 * 2  # 2 m while accelerating, then 2 m/s for 2 s


def test_clamped_unsaturated_is_unchanged() -> None:
    tr = traj(0, 10, ACC_BRAKE_HOLD)
    c = tr.clamped(EX, n(V_MAX))
    for t in (F(1), F(3), F(9, 2), F(8)):
        assert pt(c.position(EX, n(t))) == pt(tr.position(EX, n(t)))


# --------------------------------------------------------------------------------------
# min_gap / gaps_hold against hand-computed minima

L5 = n(5)


def test_min_gap_at_endpoint() -> None:
    lead, follow = traj(50, 20, ((0, 0),)), traj(0, 10, ((0, 0),))  # gap 45 + 10 t
    g, t = min_gap(EX, lead, follow, L5, n(0), n(20))
    assert (pt(g), pt(t)) == (45, 0)
    g, t = min_gap(EX, follow, lead, L5, n(0), n(4))  # reversed roles: −55 − 10 t, min at the end
    assert (pt(g), pt(t)) == (-95, 4)


def test_min_gap_at_vertex() -> None:
    # g(t) = 40 − 5 + 10 t − (20 t − t²) = 35 − 10 t + t²: vertex t = 5, g = 10
    lead, follow = traj(40, 10, ((0, 0),)), traj(0, 20, ((0, -2), (10, 0)))
    g, t = min_gap(EX, lead, follow, L5, n(0), n(20))
    assert (pt(g), pt(t)) == (10, 5)


def test_min_gap_at_breakpoint_between_pieces() -> None:
    # follower 24 m/s braking at 2 to 20 m/s at t = 2 (the leader's speed), then at 1:
    # the gap falls until t = 2 and rises after, so the minimum is the breakpoint.
    lead, follow = traj(50, 20, ((0, 0),)), traj(0, 24, ((0, -2), (2, -1), (6, 0)))
    g, t = min_gap(EX, lead, follow, L5, n(0), n(10))
    assert (pt(g), pt(t)) == (41, 2)  # 45 − 4


def test_min_gap_across_breakpoints_interior_vertex() -> None:
    # follower accelerates 20 → 26 (t = 3), then brakes at 4: faster than the leader (20) until
    # t = 4.5; g = 55 − t² to t = 3 (46), then 46 − 6 τ + 2 τ²: vertex τ = 1.5, g = 41.5
    lead, follow = traj(60, 20, ((0, 0),)), traj(0, 20, ((0, 2), (3, -4), (8, 0)))
    g, t = min_gap(EX, lead, follow, L5, n(0), n(8))
    assert (pt(g), pt(t)) == (F(83, 2), F(9, 2))


def test_min_gap_degenerate_interval() -> None:
    lead, follow = traj(40, 10, ((0, 0),)), traj(0, 20, ((0, -2), (10, 0)))
    g, t = min_gap(EX, lead, follow, L5, n(5), n(5))
    assert (pt(g), pt(t)) == (10, 5)


@pytest.mark.parametrize("hi", [n(20), None])
def test_gaps_hold_just_above_and_below_exact_min(hi) -> None:
    lead, follow = traj(40, 10, ((0, 0),)), traj(0, 20, ((0, -2), (10, 0)))
    tiny = F(1, 10**30)
    assert gaps_hold(EX, lead, follow, L5, n(0), hi, n(10))  # the minimum itself: ≥ holds
    assert gaps_hold(EX, lead, follow, L5, n(0), hi, n(10 - tiny))
    assert not gaps_hold(EX, lead, follow, L5, n(0), hi, n(10 + tiny))
    # a window that excludes the vertex (t = 5) sees the larger minimum g(6) = 11
    assert gaps_hold(EX, lead, follow, L5, n(6), n(8), n(11))
    assert not gaps_hold(EX, lead, follow, L5, n(6), n(8), n(11 + tiny))


def test_gap_ge_unbounded_tail() -> None:
    z = n(0)
    closing = traj(30, 10, ((0, 0),)).pieces(EX)[0], traj(0, 11, ((0, 0),)).pieces(EX)[0]
    assert not gap_ge(EX, *closing, L5, z, None, n(1))  # closes forever at 1 m/s
    assert gap_ge(EX, *closing, L5, z, n(10), n(1))  # 25 − 10 = 15 ≥ 1 on [0, 10]
    opening = traj(30, 12, ((0, 0),)).pieces(EX)[0], traj(0, 11, ((0, 0),)).pieces(EX)[0]
    assert gap_ge(EX, *opening, L5, z, None, n(25))
    assert not gap_ge(EX, *opening, L5, z, None, n(25 + F(1, 10**9)))


# --------------------------------------------------------------------------------------
# Interval arithmetic and square-root enclosures


@pytest.mark.parametrize("k", [0, 1, 4, 49, F(9, 4), F(1, 1024), 12345678987654321**2])
def test_sqrt_perfect_squares_exact(k) -> None:
    r = EX.sqrt(n(k), "t")
    assert r.point and r.lo * r.lo == F(k)


@pytest.mark.parametrize("root", [F(1, 100), F(1311, 100), F(2, 3)])
def test_sqrt_of_square_of_non_dyadic_rational_is_exact(root: F) -> None:
    # e.g. 13.11² from a scenario's decimals: exact, so a tie on it stays decidable
    r = EX.sqrt(n(root * root), "t")
    assert r.point and r.lo == root
    assert EX.le(r, n(root)) and not EX.lt(r, n(root))


@pytest.mark.parametrize("k", [2, 3, F(1, 3), F(124, 100), 10**12 + 1])
def test_sqrt_enclosure_tight(k) -> None:
    r = EX.sqrt(n(k), "t")
    assert not r.point
    assert r.lo >= 0 and r.lo * r.lo < F(k) < r.hi * r.hi
    assert r.hi - r.lo <= F(1, 2**190)


def test_sqrt_of_an_enclosure_encloses() -> None:
    two = EX.sqrt(n(2), "t")
    r = EX.sqrt(two, "t")  # 2^(1/4)
    assert r.lo ** 4 < 2 < r.hi ** 4 and r.hi - r.lo <= F(1, 2**190)


def test_undecided_ties() -> None:
    s2 = EX.sqrt(n(2), "t")
    with pytest.raises(Undecided):
        EX.le(s2 * s2, n(2))  # equal, but the enclosure cannot show it
    with pytest.raises(Undecided):
        EX.lt(s2, s2)
    with pytest.raises(Undecided):
        EX.div(n(1), s2 - s2, "t")  # divisor enclosure contains 0
    # decidable neighbours
    assert EX.lt(s2, n(F(14143, 10000))) and EX.lt(n(F(14142, 10000)), s2)
    assert EX.le(n(3), n(3)) and not EX.lt(n(3), n(3))


def test_undefined() -> None:
    with pytest.raises(Undefined):
        EX.sqrt(n(-1), "t")
    with pytest.raises(Undefined):
        EX.div(n(1), n(0), "t")
    with pytest.raises(Undefined):
        FLOAT.sqrt(-1e-300, "t")
    with pytest.raises(Undefined):
        FLOAT.div(1.0, 0.0, "t")
    with pytest.raises(Undefined):
        EX.pick(n(2), n(1), n(1), "t")
    assert pt(EX.pick(n(1), n(1), n(1), "t")) == 1


def test_interval_ops() -> None:
    a, b = Interval(F(-1), F(2)), Interval(F(3), F(4))
    assert a + b == Interval(F(2), F(6))
    assert a - b == Interval(F(-5), F(-1))
    assert a * b == Interval(F(-4), F(8))
    assert -a == Interval(F(-2), F(1))
    assert 1 - b == Interval(F(-3), F(-2))


# --------------------------------------------------------------------------------------
# Properties

frac = st.builds(lambda k: F(k, 4), st.integers(-40, 40))
speed = st.builds(lambda k: F(k, 4), st.integers(0, 110))  # 0 … 27.5 m/s
segments = st.lists(st.tuples(st.integers(1, 12), st.builds(lambda k: F(k, 4), st.integers(-18, 10))),
                    min_size=1, max_size=4)


def build(x0: F, v0: F, segs: list[tuple[int, F]]) -> list[tuple[F, F]]:
    out, t = [], F(0)
    for dt, a in segs:
        out.append((t, a))
        t += F(dt, 2)
    return out


@st.composite
def pair(draw):
    lx = draw(st.builds(lambda k: F(k, 4), st.integers(0, 400)))
    lead = build(lx, draw(speed), draw(segments))
    follow = build(F(0), draw(speed), draw(segments))
    t1 = draw(st.builds(lambda k: F(k, 4), st.integers(1, 100)))
    t0 = draw(st.builds(lambda k: F(k, 4), st.integers(0, 100))) % t1
    return (lx, draw(speed), lead), (F(0), draw(speed), follow), t0, t1


def at(ar, ps, t):
    """The piece of precomputed ``ps`` valid at t (as Trajectory._piece_at, without recomputing)."""
    for p in ps[:-1]:
        if ar.lt(t, p.t1):
            return p
    return ps[-1]


def gap_at(ar, lead: Trajectory, follow: Trajectory, length, t, cache=None):
    lp, fp = cache if cache is not None else (lead.pieces(ar), follow.pieces(ar))
    return at(ar, lp, t).position(ar, t) - length - at(ar, fp, t).position(ar, t)


PROP = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])


@PROP
@given(pair(), st.booleans())
def test_min_gap_is_a_lower_bound_and_attained(pr, clamp) -> None:
    (lx, lv, lsegs), (fx, fv, fsegs), t0, t1 = pr
    for ar in (EX, FLOAT):
        lead, follow = traj(lx, lv, lsegs, ar), traj(fx, fv, fsegs, ar)
        if clamp:
            lead, follow = lead.clamped(ar, ar.num(V_MAX)), follow.clamped(ar, ar.num(V_MAX))
        length = ar.num(5)
        g, t = min_gap(ar, lead, follow, length, ar.num(t0), ar.num(t1))
        assert t0 <= F(float(t)) + F(1, 10**9) and F(float(t)) <= t1 + F(1, 10**9)
        cache = (lead.pieces(ar), follow.pieces(ar))
        g_t = gap_at(ar, lead, follow, length, t, cache)
        samples = [ar.num(t0 + (t1 - t0) * F(i, 199)) for i in range(200)]
        if ar is EX:
            assert pt(g_t) == pt(g)
            assert all(pt(g) <= pt(gap_at(ar, lead, follow, length, s, cache)) for s in samples)
        else:
            tol = 1e-9 * (1 + abs(g))
            assert g_t == pytest.approx(g, abs=tol)
            assert all(g <= gap_at(ar, lead, follow, length, s, cache) + tol for s in samples)


@PROP
@given(speed, segments)
def test_clamped_speeds_stay_in_bounds(v0, segs) -> None:
    tr = traj(0, v0, build(F(0), v0, segs))
    c = tr.clamped(EX, n(V_MAX))
    cps, ps = c.pieces(EX), tr.pieces(EX)
    end = F(sum(dt for dt, _ in segs), 2) + 5
    for i in range(200):
        t = n(end * F(i, 199))
        v = pt(at(EX, cps, t).speed(EX, t))
        assert 0 <= v <= V_MAX
        # it only saturates: while the commanded speed has stayed strictly inside the bounds, they agree
        inside = all(0 < pt(p.v) < V_MAX for p in ps if pt(p.t0) <= t.lo)
        if inside and 0 < pt(at(EX, ps, t).speed(EX, t)) < V_MAX:
            assert pt(at(EX, cps, t).position(EX, t)) == pt(at(EX, ps, t).position(EX, t))


@PROP
@given(pair(), st.sampled_from([F(-1), F(0), F(1, 10**12), F(-1, 10**12), F(3)]))
def test_gaps_hold_agrees_with_min_gap(pr, delta) -> None:
    (lx, lv, lsegs), (fx, fv, fsegs), t0, t1 = pr
    lead, follow = traj(lx, lv, lsegs), traj(fx, fv, fsegs)
    g, _ = min_gap(EX, lead, follow, L5, n(t0), n(t1))
    s = g + delta
    assert gaps_hold(EX, lead, follow, L5, n(t0), n(t1), s) == EX.le(s, g)
