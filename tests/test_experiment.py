"""The preemptive strategy in traffic (``scenarios.experiment``): the waiting ramp
vehicle's fallback (units, no simulation; chaining plans: ``test_zone.py``).  The
shield: ``test_experiment_shield.py``; real SUMO runs: ``test_experiment_run.py``."""

from __future__ import annotations

from types import SimpleNamespace
from typing import Any

from mergeproof.scenarios.experiment import Preemptive
from mergeproof.scenarios.experiment.observe import lanes
from mergeproof.scenarios.experiment.waiting import wait
from mergeproof.scenarios.network import geometry
from mergeproof.scenarios.replay_sumo import LANE, POS, SPEED
from mergeproof.strategies.arith import FLOAT
from mergeproof.strategies.controllers import fallback
from mergeproof.strategies.params import DEFAULT
from mergeproof.strategies.plan import LANES
from mergeproof.strategies.state import Vehicle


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
    # R on the acceleration lane, in no plan: commanded fallback's speed one step on (past
    # the lane start it brakes to rest before the lane end); a ramp vehicle under a plan is not.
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


def test_a_released_ramp_vehicle_follows_fallback_and_a_mainline_one_idm() -> None:
    # Released from a plan or the shield on the acceleration lane, R is not handed to IDM
    # (which brakes beyond Table 1 decel for the lane end or a stopping ramp vehicle): it
    # waits, commanded fallback's speed in this very step.  A mainline vehicle goes to IDM.
    ctl, _ = _ctl()
    api = _Api()
    res = _res(150.0, 12.0, 140.0, 25.0, 20.0, 25.0)
    ctl.rows = lanes(res, ctl.lane_map)
    ctl.release(api, "R", res, 10.0)
    fb = fallback(FLOAT, DEFAULT, Vehicle("R", "CAV", "ramp", 150.0, 12.0))
    v_next = fb.vehicles[0].traj.speed(FLOAT, 0.1)
    assert "R" in ctl.waiting and ("setSpeed", "R", v_next) in api.calls
    assert ("setSpeed", "R", -1) not in api.calls and 12.0 - v_next <= 4.5 * 0.1 + 1e-9
    ctl.release(api, "f", res, 10.0)
    assert ("setSpeed", "f", -1) in api.calls and "f" not in ctl.waiting


def test_a_waiting_ramp_vehicle_is_under_the_shield() -> None:
    # Two ramp vehicles handed back at speed near the lane end: fallback alone brakes the
    # second at 3.1 m/s², for the lane end; with the first at rest 20 m ahead the shield's
    # monitor brakes it at b_f (4.5 m/s² for a CAV) from this step on.
    ctl, _ = _ctl()
    ctl.vtypes["Q"] = "CAV"
    res = _res(101.0, 24.0, 140.0, 25.0, 20.0, 25.0)
    res["Q"] = {LANE: "merge_0", POS: 125.0, SPEED: 0.0}
    ctl.waiting.update({"R", "Q"})
    api = _Api()
    wait(ctl, api, res, lanes(res, ctl.lane_map))
    v_R = dict((c[1], c[2]) for c in api.calls if c[0] == "setSpeed")["R"]
    fb = fallback(FLOAT, DEFAULT, Vehicle("R", "CAV", "ramp", 101.0, 24.0)).vehicles[0].traj.speed(FLOAT, 0.1)
    assert abs(v_R - (24.0 - 4.5 * 0.1)) < 1e-9 and v_R < fb
    assert ctl.stats.fallback_shield_steps == 1
