"""The preemptive strategy in traffic (``scenarios.experiment``): cross-plan checks and the
waiting ramp vehicle's fallback (units, no simulation).  The shield: ``test_experiment_shield.py``; real SUMO
runs: ``test_experiment_run.py``."""

from __future__ import annotations

from types import SimpleNamespace
from typing import Any

import pytest

from scenarios.experiment import Preemptive, compatible, handover_ok, rebase
from scenarios.experiment.observe import lanes
from scenarios.experiment.waiting import wait
from scenarios.network import geometry
from scenarios.replay_sumo import LANE, POS, SPEED
from strategies.arith import FLOAT
from strategies.controllers import fallback
from strategies.kinematics import Trajectory
from strategies.params import DEFAULT
from strategies.plan import LANES, Plan, VehiclePlan
from strategies.state import Vehicle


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
    return {"R": {LANE: "merge_0", POS: x_R, SPEED: v_R},
            "l": {LANE: "merge_1", POS: x_l, SPEED: v_l},
            "f": {LANE: "merge_1", POS: x_f, SPEED: v_f}}


def test_a_waiting_ramp_vehicle_follows_fallback() -> None:
    # R on the acceleration lane, in no plan: commanded fallback's speed one step on (it
    # brakes to rest where gap.accept can still start); a ramp vehicle under a plan is not.
    ctl, _ = _ctl()
    api = _Api()
    res = _res(60.0, 16.0, 140.0, 25.0, 20.0, 25.0)
    ctl.waiting.add("R")
    wait(ctl, api, res, lanes(res, ctl.lane_map))
    fb = fallback(FLOAT, DEFAULT, Vehicle("R", "CAV", "ramp", 60.0, 16.0))
    v_next = fb.vehicles[0].traj.speed(FLOAT, 0.1)
    assert api.calls == [("setSpeed", "R", v_next)] and v_next < 16.0
    api2 = _Api()
    ctl.owner["R"] = SimpleNamespace(target="R")  # type: ignore[assignment]
    wait(ctl, api2, res, lanes(res, ctl.lane_map))
    assert api2.calls == []
