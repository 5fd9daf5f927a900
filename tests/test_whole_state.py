"""Whole states: ``reference``'s ``plan`` over up to 10 vehicles per lane never puts a
planned vehicle closer than S_safe to any vehicle sharing its lane (constant model).

Hypothesis draws the states; the controller runs over exact rationals; the gaps are
computed here, independently of ``strategies.kinematics`` and ``verify.core.obligations``:
positions by integrating each plan's segment list, the minimum of each piecewise
quadratic gap from three exact samples per piece (its coefficients) and its vertex.
"""

from __future__ import annotations

import random
from fractions import Fraction as F

from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from mergeproof.strategies.arith import ExactArith, Interval
from mergeproof.strategies.controllers import plan
from mergeproof.strategies.domain import in_domain
from mergeproof.strategies.params import DEFAULT as P
from mergeproof.strategies.state import MergeState, Vehicle

EX = ExactArith()


def exact(x: object) -> F:
    return x.mid() if isinstance(x, Interval) else F(x)  # sqrt enclosures: < 2**-200 wide


def motion(x0: F, v0: F, segs: list[tuple[F, F]]):  # noqa: ANN201 - a closure
    """Position at t of a vehicle holding accel a_i from t_i (segment list, t_0 = 0)."""
    def pos(t: F) -> F:
        x, v = x0, v0
        for i, (ti, a) in enumerate(segs):
            end = segs[i + 1][0] if i + 1 < len(segs) else None
            if end is None or t < end:
                d = t - ti
                return x + v * d + a * d * d / 2
            d = end - ti
            x, v = x + v * d + a * d * d / 2, v + a * d
        raise AssertionError("unreachable")
    return pos


def min_gap(lead, follow, length: F, lo: F, hi: F, cuts: list[F]) -> F:  # noqa: ANN001
    ts = sorted({lo, hi, *[c for c in cuts if lo < c < hi]})
    best = None
    for a, b in zip(ts, ts[1:], strict=False):
        g = lambda t: lead(t) - length - follow(t)  # noqa: E731
        m = (a + b) / 2
        # quadratic through three samples: g(t) = A (t - m)^2 + B (t - m) + C
        h = (b - a) / 2
        A = (g(b) + g(a) - 2 * g(m)) / (2 * h * h) if h else F(0)
        B = (g(b) - g(a)) / (2 * h) if h else F(0)
        cands = [g(a), g(b)]
        if A > 0 and abs(B / (2 * A)) < h:
            cands.append(g(m - B / (2 * A)))
        best = min([*cands] + ([best] if best is not None else []))
    return best if best is not None else lead(lo) - length - follow(lo)


@st.composite
def states(draw: st.DrawFn) -> MergeState:
    """Up to 10 vehicles per lane across the control zone, 2-decimal numbers.  Spacings
    and speeds come from a drawn seed: Hypothesis's own integers crowd the bounds (every
    gap at S_safe), where no merge is possible and the property would hold vacuously."""
    rng = random.Random(draw(st.integers(0, 2**32 - 1)))

    def cents(lo: float, hi: float) -> F:
        return F(round(rng.uniform(lo, hi) * 100), 100)

    R = Vehicle("R", rng.choice(["CAV", "CAT"]), "ramp", cents(-390, -1), cents(10, 16.66))
    lanes = {}
    for lane, types, n in (("outer", ["CAV", "CAT"], draw(st.integers(0, 10))),
                           ("inner", ["CAV"], draw(st.integers(0, 10)))):
        x, row = cents(-700, -400), []
        for i in range(n):
            t = rng.choice(types)
            if x > 300:
                break
            row.append(Vehicle(f"{lane[0]}{i}", t, lane, x, cents(16.67, 27.77)))
            x += P.types[t].length + P.S_safe + F(round(rng.expovariate(1 / 60) * 100), 100)
        lanes[lane] = tuple(row)
    return MergeState(R, lanes["outer"], lanes["inner"])


def violations(state: MergeState) -> tuple[bool, list[str]]:
    """(did reference cooperate, the pairs closer than S_safe) for the exact plan."""
    ex = MergeState(*(Vehicle(v.id, v.vtype, v.lane, EX.num(v.x), EX.num(v.v)) for v in (state.R,)),
                    tuple(Vehicle(v.id, v.vtype, v.lane, EX.num(v.x), EX.num(v.v)) for v in state.outer),
                    tuple(Vehicle(v.id, v.vtype, v.lane, EX.num(v.x), EX.num(v.v)) for v in state.inner))
    pl = plan(ex, "reference", P, EX)
    if pl.merge_time is None:
        return False, []
    H = exact(pl.merge_time) + P.plan_hold
    rows = []  # (id, type, planned, pos, cuts, [(lane, enter, leave)])
    for vp in pl.vehicles:
        segs = [(exact(t), exact(a)) for t, a in vp.traj.segments]
        tc = exact(vp.lane_change) if vp.lane_change is not None else None
        occ = [(vp.lane, F(0), tc if tc is not None else H)]
        occ += [(vp.to_lane, tc, H)] if tc is not None else []
        assert all(exact(v) >= 0 for v in [vp.traj.v0] + [p.v for p in vp.traj.pieces(EX)]), vp.id
        rows.append((vp.id, vp.vtype, True, motion(exact(vp.traj.x0), exact(vp.traj.v0), segs),
                     [t for t, _ in segs], occ))
    planned = {vp.id for vp in pl.vehicles}
    for v in (*state.outer, *state.inner):
        if v.id not in planned:
            rows.append((v.id, v.vtype, False, motion(v.x, v.v, [(F(0), F(0))]), [], [(v.lane, F(0), H)]))
    bad = []
    for i, a in enumerate(rows):
        for b in rows[i + 1:]:
            if not (a[2] or b[2]):
                continue
            for la, a0, a1 in a[5]:
                for lb, b0, b1 in b[5]:
                    lo, hi = max(a0, b0), min(a1, b1)
                    if la != lb or lo > hi:
                        continue
                    lead, follow = (a, b) if a[3](lo) >= b[3](lo) else (b, a)
                    g = min_gap(lead[3], follow[3], P.types[lead[1]].length, lo, hi, a[4] + b[4])
                    if g < P.S_safe:
                        bad.append(f"{la}: {follow[0]} behind {lead[0]} gap {float(g):.3f} m")
    return True, bad


def test_whole_states_keep_s_safe_and_reference_cooperates() -> None:
    seen = {"states": 0, "cooperated": 0}

    @settings(max_examples=150, derandomize=True, deadline=None,
              suppress_health_check=[HealthCheck.filter_too_much, HealthCheck.too_slow])
    @given(states())
    def check(state: MergeState) -> None:
        assume(in_domain(state))
        coop, bad = violations(state)
        seen["states"] += 1
        seen["cooperated"] += coop
        assert bad == [], bad

    check()
    assert seen["states"] >= 100
    # a controller that always falls back would pass the check above vacuously
    assert seen["cooperated"] >= seen["states"] // 20, seen


def test_the_independent_gap_sees_a_collision_course() -> None:
    """The checker says no: a planned plan is not needed to find a clash (a sanity check
    of ``min_gap`` on two constant-speed vehicles that meet)."""
    lead = motion(F(50), F(20), [(F(0), F(0))])
    follow = motion(F(0), F(25), [(F(0), F(0))])
    assert min_gap(lead, follow, F(5), F(0), F(30), []) < 0
    assert min_gap(lead, follow, F(5), F(0), F(5), []) >= P.S_safe
    braking = motion(F(50), F(20), [(F(0), F(-2)), (F(10), F(0))])
    assert min_gap(braking, motion(F(0), F(20), [(F(0), F(0))]), F(5), F(0), F(10), [F(10)]) < 0
