"""The preemptive strategy in traffic (``scenarios.experiment``): cross-plan checks,
the candidate loop, gap acceptance, and a short SUMO run (real SUMO, no mocks)."""

from __future__ import annotations

import random
from types import SimpleNamespace
from typing import Any

import pytest

from scenarios.experiment import (
    _LANE,
    _POS,
    _SPEED,
    Preemptive,
    RunSpec,
    compatible,
    handover_ok,
    rebase,
    run,
    try_candidate,
)
from scenarios.network import geometry
from strategies.arith import FLOAT
from strategies.controllers import decide
from strategies.kinematics import Trajectory
from strategies.params import DEFAULT
from strategies.plan import LANES, Plan, VehiclePlan
from strategies.state import MergeState, Vehicle, candidates, neighbourhood


def _const(vid: str, lane: str, x: float, v: float, vtype: str = "CAV") -> VehiclePlan:
    return VehiclePlan(vid, vtype, lane, Trajectory(x, v, ((0.0, 0.0),)))


def _plan(*vps: VehiclePlan) -> Plan:
    return Plan("reference", ("test",), True, tuple(vps))


def test_rebase_is_the_same_motion() -> None:
    tr = Trajectory(-120.0, 20.0, ((0.0, 0.5), (3.0, -1.5), (7.5, 0.0)))
    for tau in (0.0, 1.2, 3.0, 5.0, 9.0):
        rb = rebase(tr, tau)
        for t in (0.0, 0.7, 2.5, 6.0, 12.0):
            assert rb.position(FLOAT, t) == pytest.approx(tr.position(FLOAT, tau + t), abs=1e-9)
            assert rb.speed(FLOAT, t) == pytest.approx(tr.speed(FLOAT, tau + t), abs=1e-9)


def test_compatible_finds_a_closing_pair_and_a_bad_handover() -> None:
    old = _plan(_const("a", "outer", 0.0, 20.0))
    # n 15 m behind a's rear, 5 m/s faster: the gap is 15 − 5 t.
    new = _plan(_const("n", "outer", -20.0, 25.0))
    assert compatible(new, old, 0.0, 0.5, DEFAULT)
    assert compatible(new, old, 0.0, 2.0, DEFAULT)  # gap 5 m, 5² ≤ 2·4.5·(5 − 1.24)
    assert not compatible(new, old, 0.0, 2.5, DEFAULT)  # gap 2.5 m: cannot match a's speed in time
    assert not compatible(new, old, 0.0, 4.0, DEFAULT)  # the gap itself falls below S_safe
    # The same pair seen 1 s into the old plan (a has moved 20 m ahead): more room.
    assert compatible(new, old, 1.0, 5.0, DEFAULT)  # 35 m, closing to 10 m
    # Other lanes never conflict; vehicles the old plan no longer controls are skipped.
    assert compatible(_plan(_const("n", "inner", -20.0, 25.0)), old, 0.0, 10.0, DEFAULT)
    assert compatible(new, old, 0.0, 10.0, DEFAULT, old_ids=set())


def test_compatible_sees_a_merge_into_the_lane() -> None:
    # R enters the outer lane at t = 2 s right beside the old plan's vehicle.
    R = VehiclePlan("R", "CAV", "ramp", Trajectory(0.0, 25.0, ((0.0, 0.0),)), 2.0, "outer")
    old = _plan(_const("a", "outer", 52.0, 0.0))  # a at rest, its rear at 47 m: R's front at 50 m at t = 2
    assert not compatible(_plan(R), old, 0.0, 5.0, DEFAULT)
    assert compatible(_plan(R), old, 0.0, 1.9, DEFAULT)  # R is still on the ramp lane until then
    far = _plan(_const("a", "outer", 80.0, 25.0))
    assert compatible(_plan(R), far, 0.0, 5.0, DEFAULT)


def test_handover_condition() -> None:
    assert handover_ok(DEFAULT, 1.3, 20.0, 25.0, "CAV", "CAV")  # opening: fine
    assert not handover_ok(DEFAULT, 20.0, 27.0, 7.5, "CAV", "CAV")  # 19.5 m/s faster, 20 m
    assert handover_ok(DEFAULT, 50.0, 27.0, 7.5, "CAV", "CAV")  # 19.5² ≤ 2·4.5·(50 − 1.24)
    assert handover_ok(DEFAULT, 45.0, 27.0, 7.5, "CAT", "CAV") is False
    assert handover_ok(DEFAULT, 50.0, 27.0, 17.5, "CAV", "CAV")


def test_try_candidate_is_decide() -> None:
    rng = random.Random(4)
    agree = feasible = 0
    for _ in range(60):
        R = Vehicle("R", rng.choice(("CAV", "CAT")), "ramp", rng.uniform(-300, -50), rng.uniform(12, 17))
        outer, x = [], rng.uniform(-500, -350)
        while x < 250:
            outer.append(Vehicle(f"o{len(outer)}", rng.choice(("CAV", "CAV", "CAT")), "outer", x,
                                 rng.uniform(18, 27)))
            x += rng.uniform(12, 70)
        inner, x = [], rng.uniform(-500, -350)
        while x < 250:
            inner.append(Vehicle(f"i{len(inner)}", "CAV", "inner", x, rng.uniform(20, 27)))
            x += rng.uniform(12, 70)
        state = MergeState(R, tuple(outer), tuple(inner))
        for p in candidates(FLOAT, DEFAULT, state)[:6]:
            nb = neighbourhood(state, p)
            mine, _ = try_candidate(DEFAULT, nb)
            ref = decide(FLOAT, DEFAULT, nb, "reference")
            ref_ok = ref is not None and ref.feasible
            assert (mine is not None) == ref_ok
            if mine is not None and ref is not None:
                assert mine.path == ref.path
                feasible += 1
            agree += 1
    assert agree >= 300 and feasible >= 5  # both outcomes were exercised


class _Api:
    """Records the TraCI calls of ``Preemptive`` (no simulation: a unit test of the rule)."""

    def __init__(self) -> None:
        self.calls: list[tuple[Any, ...]] = []

    def __getattr__(self, name: str) -> Any:
        return lambda *a: self.calls.append((name, *a))


def _ctl() -> tuple[Preemptive, dict[str, tuple[int, float]]]:
    geo = geometry(DEFAULT)
    lane_map = {lid: (LANES.index(lane), off) for lid, (lane, off) in geo.lane_offsets().items()}
    vtypes = {"R": "CAV", "l": "CAV", "f": "CAV"}
    return Preemptive(DEFAULT, geo, vtypes, lane_map), lane_map


def _res(x_R: float, v_R: float, x_l: float, v_l: float, x_f: float, v_f: float) -> dict[str, dict[int, Any]]:
    return {"R": {_LANE: "merge_0", _POS: x_R, _SPEED: v_R},
            "l": {_LANE: "merge_1", _POS: x_l, _SPEED: v_l},
            "f": {_LANE: "merge_1", _POS: x_f, _SPEED: v_f}}


@pytest.mark.parametrize(("x_l", "x_f", "accept"), [
    (140.0, 60.0, True),  # 35 m to the leader's rear, 35 m to the follower
    (108.0, 60.0, False),  # 3 m to the leader's rear: short of S_safe + v τ
    (140.0, 88.0, False),  # the follower 7 m behind R's rear at 25 m/s
])
def test_gap_acceptance(x_l: float, x_f: float, accept: bool) -> None:
    ctl, _ = _ctl()
    api = _Api()
    res = _res(100.0, 24.0, x_l, 25.0, x_f, 25.0)
    ctl.waiting.add("R")
    ctl._gap_accept(api, 10.0, res, ctl._lanes(res))
    assert (ctl.merging.get("R") == "gap?") is accept
    assert ctl.stats.gap_accepts == int(accept)
    speeds = [c for c in api.calls if c[0] == "setSpeed"]
    assert speeds and 0.0 <= speeds[-1][2] <= float(DEFAULT.v_max)  # R keeps a commanded speed


def test_gap_acceptance_never_beside_a_planned_vehicle() -> None:
    ctl, _ = _ctl()
    res = _res(100.0, 24.0, 140.0, 25.0, 60.0, 25.0)
    ctl.waiting.add("R")
    ctl.owner["f"] = SimpleNamespace(target="x")  # type: ignore[assignment]
    ctl._gap_accept(_Api(), 10.0, res, ctl._lanes(res))
    assert "R" not in ctl.merging


@pytest.mark.sumo
def test_short_run_manages_the_ramp_without_collisions() -> None:
    spec = RunSpec(1000, 600, "preemptive", 1, 90.0, 150.0)
    a = run(spec)
    c = a["control"]
    assert a["collisions"] == []
    assert c["adopted"] >= 3 and c["merged_plan"] >= 2  # plans really merge ramp vehicles
    assert c["chained"] >= 1  # consecutive ramp vehicles were planned side by side
    assert c["max_divergence_m"] < 0.05  # SUMO executed the plans
    n_ramp = c["merged_plan"] + c["merged_gap"] + c["merged_free"]
    assert n_ramp >= a["ramp_n"]  # every measured ramp vehicle merged by a counted mechanism
    b = run(spec)
    assert {k: v for k, v in b.items() if k not in ("wall_s", "step_time_s", "control_time_s")} == \
        {k: v for k, v in a.items() if k not in ("wall_s", "step_time_s", "control_time_s")}
