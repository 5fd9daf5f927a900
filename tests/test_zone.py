"""The zone coordinator (``strategies.zone``): every ramp vehicle decided, plans chained.

The chaining property is checked on the trajectories themselves, exactly: for seeded
random zones, every two vehicles of two different decisions that share a lane keep
S_safe wherever both use it until the earlier release (``kinematics.min_gap`` over
exact rationals, on the physical motion) — not by the coordinator's own check.
"""

from __future__ import annotations

import random
from fractions import Fraction

from mergeproof.strategies.arith import FLOAT, ExactArith
from mergeproof.strategies.controllers import plan
from mergeproof.strategies.kinematics import Trajectory, common, min_gap
from mergeproof.strategies.params import DEFAULT
from mergeproof.strategies.plan import LANES, Plan, VehiclePlan
from mergeproof.strategies.safety import lane_occupancy
from mergeproof.strategies.state import Committed, MergeState, Vehicle
from mergeproof.strategies.zone import Zone, coordinate, release, seen_from

EX = ExactArith()


def _v(vid: str, lane: str, x: float, v: float, vtype: str = "CAV") -> Vehicle:
    return Vehicle(vid, vtype, lane, Fraction(x), Fraction(v))


def test_a_lone_ramp_vehicle_merges() -> None:
    (p,) = coordinate(Zone((_v("R", "ramp", -200.0, 16.0),), (), ()), "reference", DEFAULT, EX)
    assert p.path == ("gap.accept",)
    assert p.merge_x is not None
    assert EX.le(EX.num(DEFAULT.types["CAV"].length), p.merge_x) and EX.le(p.merge_x, EX.num(DEFAULT.L_b))


def test_every_ramp_vehicle_gets_a_decision_front_to_back() -> None:
    ramp = (_v("r2", "ramp", -150.0, 16.0), _v("r1", "ramp", -60.0, 16.0, "CAT"),
            _v("r3", "ramp", -260.0, 15.0))
    out = coordinate(Zone(ramp, (_v("m", "outer", -80.0, 25.0),), ()), "reference", DEFAULT, EX)
    assert len(out) == 3
    assert [p.vehicle(r).id for p, r in zip(out, ("r1", "r2", "r3"), strict=True)] == ["r1", "r2", "r3"]


def test_seen_from_is_the_same_motion() -> None:
    tr = Trajectory(Fraction(-40), Fraction(20), ((Fraction(0), Fraction(1)), (Fraction(3), Fraction(-2)),
                                                    (Fraction(6), Fraction(0))))
    vp = VehiclePlan("R", "CAV", "ramp", tr, Fraction(5), "outer")
    for tau in (Fraction(0), Fraction(2), Fraction(3), Fraction(11, 2), Fraction(7)):
        sv = seen_from(EX, DEFAULT, vp, tau)
        for s in (Fraction(0), Fraction(1, 3), Fraction(4)):
            assert sv.traj.position(EX, EX.num(s)) == tr.position(EX, EX.num(tau + s))
            assert sv.traj.speed(EX, EX.num(s)) == tr.speed(EX, EX.num(tau + s))
        assert sv.lane_at(0) == vp.lane_at(tau)
    assert seen_from(EX, DEFAULT, vp, EX.num(7)).lane == "outer"  # the change is over


def test_a_committed_vehicle_is_checked_along_its_plan_and_is_never_p() -> None:
    # A vehicle braking to rest in the outer lane right where R would merge: against it at
    # constant speed the gap ahead would be wide open; along its plan it is not.
    brake = ((Fraction(0), Fraction(-4)), (Fraction(5), Fraction(0)))
    stop = VehiclePlan("b", "CAV", "outer", Trajectory(Fraction(-60), Fraction(20), brake))
    R = _v("R", "ramp", -40.0, 16.0)
    free = plan(MergeState(R, (_v("b", "outer", -60.0, 20.0),), ()), "reference", DEFAULT, EX)
    held = plan(MergeState(R, (_v("b", "outer", -60.0, 20.0),), (), committed=(Committed(stop),)),
                "reference", DEFAULT, EX)
    assert free.path != ("fallback",)
    assert "b" not in held.ids
    if held.path != ("fallback",):  # then R merges ahead of b, never behind it into the stop
        assert _min_gap_ok(held.vehicle("R"), stop, None)


def test_admit_and_budget_only_narrow_the_choice() -> None:
    state = MergeState(_v("R", "ramp", -100.0, 16.0), (_v("m", "outer", -120.0, 25.0),), ())
    assert plan(state, "reference", DEFAULT, EX, admit=lambda pl, st: False).path == ("fallback",)
    only_gaps = plan(state, "reference", DEFAULT, EX, budget=0)
    assert only_gaps.coop is None


def _min_gap_ok(a: VehiclePlan, b: VehiclePlan, until: object) -> bool:
    """a and b keep S_safe wherever both use a lane, up to ``until`` (exact, physical)."""
    P, vmax = DEFAULT, DEFAULT.v_max
    for lane in LANES:
        oa, ob = lane_occupancy(EX, P, a, lane), lane_occupancy(EX, P, b, lane)
        if oa is None or ob is None:
            continue
        lo, hi = common(EX, *oa, *ob)
        hi = EX.num(200) if hi is None else hi
        if until is not None:
            hi = EX.min(hi, until)
        if EX.lt(hi, lo):
            continue
        ta, tb = a.traj.clamped(EX, EX.num(vmax)), b.traj.clamped(EX, EX.num(vmax))
        lead_a = EX.le(tb.position(EX, lo), ta.position(EX, lo))
        lead, follow, lv = (ta, tb, a) if lead_a else (tb, ta, b)
        g, _ = min_gap(EX, lead, follow, EX.num(P.types[lv.vtype].length), lo, hi)
        if EX.lt(g, EX.num(P.S_safe)):
            return False
    return True


def _release(p: Plan) -> object:
    return release(EX, DEFAULT, p)


def test_chained_decisions_keep_s_safe_between_them() -> None:
    rng = random.Random(7)
    pairs = 0
    for _ in range(25):
        ramp = tuple(_v(f"r{i}", "ramp", -300.0 + 70 * i + rng.uniform(0, 40), rng.uniform(8, 16.6),
                        rng.choice(("CAV", "CAT"))) for i in range(3))
        outer, x = [], -450.0
        for i in range(rng.randint(0, 6)):
            x += rng.uniform(30, 140)
            outer.append(_v(f"o{i}", "outer", x, rng.uniform(20, 27), rng.choice(("CAV", "CAT"))))
        out = coordinate(Zone(ramp, tuple(outer), ()), "reference", DEFAULT, EX)
        taken = [(p, _release(p)) for p in out if p.path != ("fallback",)]
        for i, (p, rp) in enumerate(taken):
            for q, rq in taken[i + 1:]:
                until = rp if rq is None else rq if rp is None else EX.min(rp, rq)
                for a in p.vehicles:
                    for b in q.vehicles:
                        pairs += 1
                        assert _min_gap_ok(a, b, until), (p.path, q.path, a.id, b.id)
            # A waiting R decided before p's (ahead of it) rests on the ramp along its
            # fallback: p's R merges before it or stops behind it.  (One decided after
            # follows its fallback under its own car-following: traffic outside the plan.)
            for f in out[:out.index(p)]:
                if f.path == ("fallback",):
                    pairs += 1
                    assert _min_gap_ok(p.vehicle(p.order["ramp"][0]), f.vehicles[0], rp)
    assert pairs > 20  # the property was exercised


def test_the_float_and_exact_coordinators_agree() -> None:
    rng = random.Random(3)
    for _ in range(10):
        ramp = tuple(_v(f"r{i}", "ramp", -280.0 + 90 * i + rng.uniform(0, 30), 16.0) for i in range(2))
        outer = tuple(_v(f"o{i}", "outer", -400.0 + 110 * i + rng.uniform(0, 20), 25.0) for i in range(4))
        def fl_(vs: tuple[Vehicle, ...]) -> tuple[Vehicle, ...]:
            return tuple(Vehicle(v.id, v.vtype, v.lane, float(v.x), float(v.v)) for v in vs)
        fl = coordinate(Zone(fl_(ramp), fl_(outer), ()), "reference", DEFAULT, FLOAT)
        ex = coordinate(Zone(ramp, outer, ()), "reference", DEFAULT, EX)
        assert [p.path for p in fl] == [p.path for p in ex]
