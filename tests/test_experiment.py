"""The preemptive strategy in traffic (``scenarios.experiment``): cross-plan checks and gap
acceptance (units, no simulation).  The shield: ``test_experiment_shield.py``; real SUMO
runs: ``test_experiment_run.py``."""

from __future__ import annotations

from types import SimpleNamespace
from typing import Any

import pytest

from scenarios.experiment import Preemptive, compatible, handover_ok, rebase
from scenarios.experiment.gap_accept import gap_accept
from scenarios.experiment.observe import lanes
from scenarios.network import geometry
from scenarios.replay_sumo import LANE, POS, SPEED
from strategies.arith import FLOAT
from strategies.kinematics import Trajectory
from strategies.params import DEFAULT
from strategies.plan import LANES, Plan, VehiclePlan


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
    gap_accept(ctl, api, res, lanes(res, ctl.lane_map))
    assert (ctl.merging.get("R") == "gap?") is accept
    assert ctl.stats.gap_accepts == int(accept)
    speeds = [c for c in api.calls if c[0] == "setSpeed"]
    assert speeds and 0.0 <= speeds[-1][2] <= float(DEFAULT.v_max)  # R keeps a commanded speed


def test_gap_acceptance_never_beside_a_planned_vehicle() -> None:
    ctl, _ = _ctl()
    res = _res(100.0, 24.0, 140.0, 25.0, 60.0, 25.0)
    ctl.waiting.add("R")
    ctl.owner["f"] = SimpleNamespace(target="x")  # type: ignore[assignment]
    gap_accept(ctl, _Api(), res, lanes(res, ctl.lane_map))
    assert "R" not in ctl.merging


def test_gap_acceptance_keeps_the_shields_entry_condition() -> None:
    # Both neighbours leave a safe gap, but a vehicle under the shield farther back (g at
    # 27 m/s, 45 m behind R's rear, R at 10 m/s) would not be in Inv behind R: refused.
    ctl, _ = _ctl()
    ctl.vtypes["g"] = "CAV"
    res = _res(100.0, 10.0, 140.0, 25.0, 60.0, 10.0)
    res["g"] = {LANE: "merge_1", POS: 50.0, SPEED: 27.0}
    ctl.waiting.add("R")
    ctl.braking.add("g")
    gap_accept(ctl, _Api(), res, lanes(res, ctl.lane_map))
    assert "R" not in ctl.merging and ctl.stats.gap_refused_entry == 1
    ctl.braking.discard("g")  # the same vehicle in SUMO's own driving: not the shield's to protect
    gap_accept(ctl, _Api(), res, lanes(res, ctl.lane_map))
    assert ctl.merging.get("R") == "gap?" and ctl.stats.gap_refused_entry == 1
