"""The prediction allowance of the experiment's gate check and the revalidation of running
plans (``decide.gates_ok``, ``bookkeeping.revalidate``): units on scripted states."""

from __future__ import annotations

from typing import Any

import pytest
from mergeproof.scenarios.experiment import Preemptive
from mergeproof.scenarios.experiment.bookkeeping import revalidate
from mergeproof.scenarios.experiment.decide import PREDICT_DRIFT, PREDICT_FLOOR, gates_ok
from mergeproof.scenarios.experiment.observe import lanes
from mergeproof.scenarios.network import geometry
from mergeproof.scenarios.replay_sumo import LANE, POS, SPEED
from mergeproof.strategies.kinematics import Trajectory
from mergeproof.strategies.params import DEFAULT
from mergeproof.strategies.plan import LANES, Plan, VehiclePlan

V = 20.0  # m/s: everyone's speed
T_MERGE = 20.0  # s: when R's planned change is due


class Api:
    """Records the TraCI calls of ``Preemptive``."""

    def __init__(self) -> None:
        self.calls: list[tuple[Any, ...]] = []

    def __getattr__(self, name: str) -> Any:
        return lambda *a: self.calls.append((name, *a))


def driver() -> Preemptive:
    geo = geometry(DEFAULT)
    lane_map = {lid: (LANES.index(lane), off) for lid, (lane, off) in geo.lane_offsets().items()}
    return Preemptive(DEFAULT, geo, {"R": "CAV", "f": "CAV"}, lane_map)


def merge_plan(x_R: float) -> Plan:
    """R on the ramp lane at V merges at T_MERGE; nobody else is planned."""
    R = VehiclePlan("R", "CAV", "ramp", Trajectory(x_R, V, ((0.0, 0.0),)), T_MERGE, "outer")
    return Plan("reference", ("test",), True, (R,))


def state(x_R: float, gap: float) -> dict[str, Any]:
    """R on the ramp lane; the unplanned f in the outer lane, ``gap`` m behind R's tail
    as predicted at R's change (both at V)."""
    return {"R": {LANE: "merge_0", POS: x_R, SPEED: V},
            "f": {LANE: "merge_1", POS: x_R - 5.0 - gap, SPEED: V}}


def least_gap(ctl: Preemptive, since: float) -> float:
    """The smallest follower gap (to 1 mm) at which ``gates_ok`` admits the plan, R and f
    observed ``since`` s after the decision (both moved on at V)."""
    lo, hi = 0.0, 200.0
    while hi - lo > 1e-3:
        g = (lo + hi) / 2
        res = state(-100.0 + V * since, g)
        ok = gates_ok(ctl, merge_plan(-100.0), res, lanes(res, ctl.lane_map), since=since)
        lo, hi = (lo, g) if ok else (g, hi)
    return hi


def test_an_unplanned_neighbour_is_allowed_to_drift_until_the_gate() -> None:
    ctl = driver()
    near = least_gap(ctl, T_MERGE - 0.1)  # the gate step itself: only the floor is left
    far = least_gap(ctl, 0.0)  # 19.9 s before it
    assert far - near == pytest.approx(PREDICT_DRIFT * (T_MERGE - 0.1), abs=0.01)
    assert near > PREDICT_FLOOR


def test_a_plan_whose_gate_traffic_has_closed_is_ended_and_R_is_asked_again() -> None:
    ctl, api = driver(), Api()
    plan = merge_plan(-100.0)
    ok_gap = least_gap(ctl, 0.0) + 1.0
    res = state(-100.0, ok_gap)
    ctl.rows = lanes(res, ctl.lane_map)
    ctl.adopt(api, plan, "R", 0.0, 0, T_MERGE + 1.0)
    t = 5.0  # 5 s on, as planned: kept
    res = state(-100.0 + V * t, ok_gap)
    ctl.rows = rows = lanes(res, ctl.lane_map)
    revalidate(ctl, api, t, res, rows)
    assert ctl.stats.replanned == 0 and ctl.owner
    # f has come 2 m closer than predicted: beyond the allowance left for 15 s, ended.
    res = state(-100.0 + V * t, ok_gap - 1.0 - PREDICT_DRIFT * 5.0 - 2.0)
    ctl.rows = rows = lanes(res, ctl.lane_map)
    revalidate(ctl, api, t, res, rows)
    assert ctl.stats.replanned == 1 and not ctl.owner and not ctl.active
    assert "R" in ctl.waiting and ctl.next_ask["R"] == t  # decided again in this round
