"""The replay engine against hand-built plans (no controller involved)."""

from __future__ import annotations

import json
from typing import Any

import pytest
from mergeproof.scenarios.replay import Replayer, replay_files
from mergeproof.scenarios.scenario import Scenario, validate
from mergeproof.strategies.kinematics import Trajectory
from mergeproof.strategies.plan import Plan, VehiclePlan
from mergeproof.strategies.state import MergeState

pytestmark = pytest.mark.sumo


def scenario(name: str, vehicles: list[dict[str, Any]], horizon: float = 10.0, **extra: Any) -> Scenario:
    doc = {"format": "mergeproof.scenario/1", "name": name, "horizon": horizon, "vehicles": vehicles, **extra}
    return validate(doc, f"<{name}>")


def veh(id: str, lane: str, x: float, v: float, type: str = "CAV") -> dict[str, Any]:
    return {"id": id, "type": type, "lane": lane, "x": x, "v": v}


def planned(
    id: str, lane: str, x: float, v: float, segs: tuple[tuple[float, float], ...], **kw: Any
) -> VehiclePlan:
    return VehiclePlan(id, kw.pop("vtype", "CAV"), lane, Trajectory(x, v, segs), **kw)


def plan_of(*vps: VehiclePlan) -> Plan:
    return Plan(controller="test", path=("test",), feasible=True, vehicles=vps)


@pytest.fixture(scope="module")
def rp():
    import libsumo

    if libsumo.isLoaded():  # left running by an earlier module: this one counts its own start
        libsumo.close()
    with Replayer() as r:
        yield r


# A far-away ramp vehicle: every scenario needs a target.
FAR_R = veh("R", "ramp", -380.0, 0.0)


def test_follows_piecewise_plan(rp: Replayer) -> None:
    # Switches at 3.05 s and 17.33 s fall between steps; the run crosses main_in -> merge.
    segs = ((0.0, 1.0), (3.05, -0.5), (10.0, 0.0), (17.33, 0.8), (22.0, 0.0))
    scn = scenario("track", [FAR_R, veh("a", "outer", -500.0, 20.0)], horizon=30.0)
    res = rp.run(scn, "reference", plan_override=plan_of(planned("a", "outer", -500.0, 20.0, segs)))
    assert res["plan_divergence_m"] <= 0.005
    assert not res["collisions"] and not res["emergency_braking"]


def test_overlap_is_one_collision(rp: Replayer) -> None:
    vs = [FAR_R, veh("l", "outer", -800.0, 15.0), veh("f", "outer", -830.0, 25.0)]
    p = plan_of(
        planned("l", "outer", -800.0, 15.0, ((0.0, 0.0),)),
        planned("f", "outer", -830.0, 25.0, ((0.0, 0.0),)),
    )
    res = rp.run(scenario("crash", vs), "reference", plan_override=p)
    assert res["verdict"] == "collision"
    assert len(res["collisions"]) == 1
    c = res["collisions"][0]
    assert {c["collider"], c["victim"]} == {"l", "f"} and c["lane"] == "outer"
    assert 2.4 <= c["time"] <= 2.7  # contact after 25 m at 10 m/s closing speed


def test_close_pair_is_gap_violation(rp: Replayer) -> None:
    vs = [FAR_R, veh("l", "outer", -800.0, 20.0), veh("f", "outer", -806.0, 20.0)]
    p = plan_of(
        planned("l", "outer", -800.0, 20.0, ((0.0, 0.0),)),
        planned("f", "outer", -806.0, 20.0, ((0.0, 0.0),)),
    )
    res = rp.run(scenario("close", vs), "reference", plan_override=p)
    assert res["verdict"] == "gap_violation"
    assert res["min_gap"]["value"] == pytest.approx(1.0, abs=0.01)
    assert (res["min_gap"]["leader"], res["min_gap"]["follower"]) == ("l", "f")
    pairs = [(g["leader"], g["follower"]) for g in res["gap_violations"]]
    assert pairs == [("l", "f")]  # one episode, reported once
    assert res["gap_violations"][0]["time"] == 0.0


def test_none_merges_by_itself(rp: Replayer) -> None:
    scn = scenario("free", [veh("R", "ramp", -100.0, 15.0), veh("o", "outer", -600.0, 25.0)], horizon=30.0)
    res = rp.run(scn, "none")
    assert res["verdict"] == "safe", res
    assert res["merged"] and 0.0 <= res["merge_x"] <= 200.0
    assert res["path"] == [] and res["plan_divergence_m"] == 0.0


def test_deterministic_and_one_start(rp: Replayer) -> None:
    a = scenario("a", [veh("R", "ramp", -50.0, 14.0), veh("o", "outer", -80.0, 24.0, "CAT")], horizon=20.0)
    b = scenario("b", [veh("R", "ramp", -150.0, 16.0), veh("i", "inner", -60.0, 26.0)], horizon=20.0)
    first = json.dumps(rp.run(a, "none"))
    rp.run(b, "none")
    again = json.dumps(rp.run(a, "none"))
    # A second Replayer in the same process reuses the running simulation.
    with Replayer() as other:
        third = json.dumps(other.run(a, "none"))
    assert other.starts == 0
    assert rp.starts == 1  # the module's runs all went through one libsumo.start
    assert first == again == third


def test_lane_change_at_planned_instant(rp: Replayer) -> None:
    # R changes from the acceleration lane to the outer lane at 1.25 s (between steps).
    scn = scenario("lc", [veh("R", "ramp", 20.0, 20.0, "CAT")])
    r_plan = planned("R", "ramp", 20.0, 20.0, ((0.0, 0.0),), vtype="CAT", lane_change=1.25, to_lane="outer")
    p = plan_of(r_plan)
    res = rp.run(scn, "reference", plan_override=p)
    assert res["verdict"] == "safe", res
    assert res["merge_time"] == pytest.approx(1.3) and res["merge_x"] == pytest.approx(46.0)


def test_replay_files_validates_first(tmp_path) -> None:
    from mergeproof.scenarios.errors import InputError

    good = tmp_path / "a.json"
    good.write_text(json.dumps({"format": "mergeproof.scenario/1", "name": "g", "vehicles": [FAR_R]}))
    bad = tmp_path / "b.json"
    bad.write_text(json.dumps({"format": "mergeproof.scenario/1", "name": "b", "vehicles": []}))
    with pytest.raises(InputError):
        replay_files([str(tmp_path)], "none")
    bad.unlink()
    (out,) = replay_files([str(tmp_path)], "none")
    assert out["source"] == str(good) and out["expect"] is None


def test_lane_change_while_crossing_edges(rp: Replayer) -> None:
    # p passes x = 0 (main_in -> merge) in the very step it changes to the inner lane.
    scn = scenario("cross", [FAR_R, veh("p", "outer", -1.0, 20.0)])
    p = plan_of(planned("p", "outer", -1.0, 20.0, ((0.0, 0.0),), lane_change=0.05, to_lane="inner"))
    res = rp.run(scn, "reference", plan_override=p)
    assert res["verdict"] == "no_merge"  # not "diverged": the lane change happened on time
    assert res["plan_divergence_m"] <= 0.005


def test_dead_end_is_diverged_and_emergency(rp: Replayer) -> None:
    # A plan that never merges drives R into the acceleration lane's end: SUMO stops it
    # there at once, whatever speed mode 32 says.
    scn = scenario("dead", [veh("R", "ramp", 150.0, 20.0, "CAT")], horizon=5.0)
    res = rp.run(scn, "reference", plan_override=plan_of(planned("R", "ramp", 150.0, 20.0, ((0.0, 0.0),))))
    assert res["verdict"] == "diverged" and not res["merged"]
    (eb,) = res["emergency_braking"]
    assert eb["vehicle"] == "R" and eb["decel"] > 100.0


def test_fallback_replans_every_second(rp: Replayer, monkeypatch: pytest.MonkeyPatch) -> None:
    import mergeproof.scenarios.replay_run as replay_run

    calls: list[float] = []

    def fake(state: MergeState, controller: str, P: Any) -> Plan:
        R = state.R
        calls.append(R.x)
        hold = VehiclePlan("R", "CAV", "ramp", Trajectory(R.x, R.v, ((0.0, 0.0),)))
        if len(calls) < 3:
            return Plan("reference", ("fallback",), True, (hold,))
        merge = VehiclePlan("R", "CAV", "ramp", Trajectory(R.x, R.v, ((0.0, 0.0),)), 0.5, "outer")
        return Plan("reference", ("lc.direct", "gap.ok"), True, (merge,))

    monkeypatch.setattr(replay_run, "decide", fake)
    scn = scenario("fb", [veh("R", "ramp", 10.0, 10.0), veh("o", "outer", -500.0, 20.0)])
    res = rp.run(scn, "reference")
    assert [round(x, 6) for x in calls] == [10.0, 20.0, 30.0]  # t = 0, 1, 2 s
    assert res["path"] == ["fallback", "lc.direct", "gap.ok"]
    assert res["merged"] and res["merge_time"] == pytest.approx(2.5)
    assert res["verdict"] == "safe" and res["plan_divergence_m"] <= 0.005


def test_exact_insertion_at_boundaries(rp: Replayer) -> None:
    # Edge ends, the dead end, a ramp speed above the ramp limit: all inserted exactly
    # (run() raises otherwise), none moved before t = 0.
    vs = [
        veh("R", "ramp", 0.0, 25.0), veh("r2", "ramp", -395.0, 10.0), veh("r3", "ramp", 200.0, 0.0),
        veh("a", "outer", 0.0, 20.0), veh("b", "outer", 200.0, 20.0), veh("c", "inner", 700.0, 27.0),
        veh("d", "outer", -993.0, 0.0, "CAT"), veh("e", "inner", 1.0, 27.7),
    ]  # fmt: skip
    res = rp.run(scenario("edges", vs, horizon=0.1, target="R"), "none")
    assert res["min_gap"]["time"] == 0.0 or res["min_gap"]["value"] > 0.0


def _reference_plan(scn: Scenario, neighbourhood_only: bool = False) -> Plan:
    """reference's first decision for ``scn`` over floats, as the replay makes it; with
    ``neighbourhood_only`` the plan ``decide`` finds for the first §3.2.1 candidate that
    has one, before the whole-state check (what the controller adopted before it)."""
    from mergeproof.scenarios.replay import merge_state
    from mergeproof.strategies.arith import FLOAT
    from mergeproof.strategies.controllers import decide, plan
    from mergeproof.strategies.state import Vehicle, candidates, neighbourhood

    vehicles = [Vehicle(v.id, v.type, v.lane, float(v.x), float(v.v)) for v in scn.vehicles]
    state = merge_state(scn.target, vehicles, scn.world())
    if not neighbourhood_only:
        return plan(state, "reference", scn.world(), FLOAT)
    found = (decide(FLOAT, scn.world(), neighbourhood(state, p), "reference")
             for p in candidates(FLOAT, scn.world(), state))
    return next(pl for pl in found if pl is not None)


def test_whole_state_check_refuses_a_plan_that_collides_blind(rp: Replayer) -> None:
    """reference's neighbourhood plan holds p (its cooperating vehicle's p−1) at 27 m/s;
    the slower truck ahead of it is in no neighbourhood.  Followed blind p runs into it.
    The whole-state check (``safety.traffic_conditions``) refuses that plan, so ``plan()``
    never adopts it (before the check, Ref-12's runtime rule handed it back)."""
    scn = scenario("blind", [veh("pm1", "outer", -94.6, 15.0, "CAT"), veh("p", "outer", -107.6, 25.4),
                             veh("pp1", "outer", -169.8, 18.7, "CAT"), veh("R", "ramp", -141.7, 9.2, "CAT")],
                   horizon=40.0, target="R")
    local = _reference_plan(scn, neighbourhood_only=True)
    assert local.path == ("catcat.ramp_adjust",)
    blind = rp.run(scn, "reference", plan_override=local)
    assert blind["verdict"] == "collision", blind["verdict"]
    assert _reference_plan(scn).path != local.path
    monitored = rp.run(scn, "reference")
    assert monitored["decisions"][0]["path"] != list(local.path)
    assert monitored["collisions"] == [] and monitored["verdict"] in ("safe", "no_merge"), monitored


def test_runtime_shield_keeps_a_planned_lane_change_out_of_unplanned_traffic(rp: Replayer) -> None:
    """A vacuity witness of gap.both that collided before Ref-12's lane-change rule:
    reference plans lc.direct for pm1 (p's leader), pm1 to change to the inner lane at
    14.7 s.  pp1, in no plan, overtakes p on the inner lane at 4.5 s and is right behind
    that spot at 14.7 s.  Followed blind, pm1 changes in front of pp1 and they collide
    (test_replay_decisions: under the shield the entry check refuses the change)."""
    scn = scenario("intruder", [veh("qp1", "inner", -699.0, 17.0), veh("pm1", "outer", -280.8975, 19.125),
                                veh("p", "outer", -287.3, 17.0), veh("pp1", "outer", -385.0, 25.5),
                                veh("R", "ramp", -143.0, 11.0, "CAT")], horizon=40.0, target="R")
    first = _reference_plan(scn, neighbourhood_only=True)
    assert first.path == ("lc.direct", "gap.no_leader")
    assert {vp.id: vp.to_lane for vp in first.vehicles}["pm1"] == "inner"
    blind = rp.run(scn, "reference", plan_override=first)
    assert blind["verdict"] == "collision", blind["verdict"]
    # The whole-state check already refuses this plan (pp1 at its speed closes on p);
    # the shield, whose entry check catches pp1's overtaking, has nothing left to do here.
    monitored = rp.run(scn, "reference")
    assert monitored["decisions"][0]["path"] != list(first.path), monitored["path"]
    assert monitored["collisions"] == [] and monitored["verdict"] in ("safe", "no_merge"), monitored
