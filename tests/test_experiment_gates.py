"""The experiment around a planned lane change: the prediction allowance of its gate check,
the revalidation of running plans and the IDM headway of the new follower
(``decide.gates_ok``, ``bookkeeping.revalidate``, ``driver.relax_new_follower``): units on
scripted states."""

from __future__ import annotations

from typing import Any

import pytest
from mergeproof.scenarios.experiment import Preemptive
from mergeproof.scenarios.experiment.bookkeeping import revalidate
from mergeproof.scenarios.experiment.decide import PREDICT_DRIFT, PREDICT_FLOOR, gates_ok
from mergeproof.scenarios.experiment.observe import lanes
from mergeproof.scenarios.experiment.shielding import Move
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
    return Preemptive(DEFAULT, geo, {"R": "CAV", "f": "CAV", "g": "CAV"}, lane_map)


def merge_plan(x_R: float) -> Plan:
    """R on the ramp lane at V merges at T_MERGE; nobody else is planned."""
    R = VehiclePlan("R", "CAV", "ramp", Trajectory(x_R, V, ((0.0, 0.0),)), T_MERGE, "outer")
    return Plan("reference", ("test",), True, (R,))


def state(x_R: float, gap: float) -> dict[str, Any]:
    """R on the ramp lane; the unplanned f in the outer lane, ``gap`` m behind R's tail
    as predicted at R's change (both at V)."""
    return {"R": {LANE: "merge_0", POS: x_R, SPEED: V},
            "f": {LANE: "merge_1", POS: x_R - 5.0 - gap, SPEED: V}}


def least_gap(ctl: Preemptive, since: float, allowance: bool = True) -> float:
    """The smallest follower gap (to 1 mm) at which ``gates_ok`` admits the plan, R and f
    observed ``since`` s after the decision (both moved on at V)."""
    lo, hi = 0.0, 200.0
    while hi - lo > 1e-3:
        g = (lo + hi) / 2
        res = state(-100.0 + V * since, g)
        rows = lanes(res, ctl.lane_map)
        ok = gates_ok(ctl, merge_plan(-100.0), res, rows, since=since, allowance=allowance)
        lo, hi = (lo, g) if ok else (g, hi)
    return hi


def test_an_unplanned_neighbour_is_allowed_to_drift_until_the_gate() -> None:
    ctl = driver()
    near = least_gap(ctl, T_MERGE - 0.1)  # the gate step itself: only the floor is left
    far = least_gap(ctl, 0.0)  # 19.9 s before it
    assert far - near == pytest.approx(PREDICT_DRIFT * (T_MERGE - 0.1), abs=0.01)
    assert near > PREDICT_FLOOR


def test_a_plan_its_gate_would_refuse_now_is_ended_and_R_is_asked_again() -> None:
    ctl, api = driver(), Api()
    plan = merge_plan(-100.0)
    ok_gap = least_gap(ctl, 0.0) + 1.0
    res = state(-100.0, ok_gap)
    ctl.rows = lanes(res, ctl.lane_map)
    ctl.adopt(api, plan, "R", 0.0, 0, T_MERGE + 1.0)
    t = 5.0  # 5 s on, f 3 m closer than predicted: beyond the adoption's allowance, not refused
    res = state(-100.0 + V * t, ok_gap - 3.0)
    ctl.rows = rows = lanes(res, ctl.lane_map)
    assert not gates_ok(ctl, plan, res, rows, since=t)
    revalidate(ctl, api, t, res, rows)
    assert ctl.stats.replanned == 0 and ctl.owner
    # f has come so close that the gate would refuse the change at its present speed: ended.
    res = state(-100.0 + V * t, least_gap(ctl, t, allowance=False) - 0.01)
    ctl.rows = rows = lanes(res, ctl.lane_map)
    revalidate(ctl, api, t, res, rows)
    assert ctl.stats.replanned == 1 and not ctl.owner and not ctl.active
    assert "R" in ctl.waiting and ctl.next_ask["R"] == t  # decided again in this round


@pytest.mark.parametrize("planned", [False, True])
def test_the_follower_a_planned_change_cuts_in_front_of_gets_a_headway_that_fits(planned: bool) -> None:
    # R changes into the outer lane 7.7 m (bumper to bumper) ahead of f, both at 26 m/s:
    # IDM's τ = 1 s wants 28 m and braked at 9 m/s² (1400/500, seed 2).  g is further back.
    ctl, api = driver(), Api()
    res = {"R": {LANE: "merge_0", POS: 100.0, SPEED: 26.0},
           "f": {LANE: "merge_1", POS: 100.0 - 5.0 - 7.7, SPEED: 26.0},
           "g": {LANE: "merge_1", POS: 40.0, SPEED: 26.0}}
    ctl.rows = lanes(res, ctl.lane_map)
    under = {"R", "f"} if planned else {"R"}
    ctl.relax_new_follower(api, Move("R", "CAV", 100.0, 26.0, 1), res, 10.0, under)
    taus = [c for c in api.calls if c[0] == "setTau"]
    if planned:  # a planned follower is the plan's, not IDM's
        assert taus == [] and ctl.stats.relaxed == 0
        return
    assert [c[1] for c in taus] == ["f"] and ctl.stats.relaxed == 1
    tau = taus[0][2]
    mg = next(c[2] for c in api.calls if c[0] == "setMinGap")
    assert 0.1 <= tau < float(DEFAULT.idm_tau) and mg <= 7.7
    assert mg + tau * 26.0 <= 7.7 + 1e-9  # IDM's desired gap fits the gap it has
    assert ctl.relax["f"][0] == 10.0  # regained from now on (``relax_gaps``)
