"""SPEC §5 ``decisions`` and ``shield`` of a replay result, in real libsumo replays."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest
from mergeproof.scenarios.replay import Replayer
from mergeproof.scenarios.scenario import Scenario, validate
from mergeproof.strategies.domain import in_domain
from mergeproof.strategies.params import DEFAULT
from mergeproof.strategies.state import MergeState

pytestmark = pytest.mark.sumo

CORPUS = Path(__file__).resolve().parents[1] / "scenarios" / "corpus"


def braking_leader() -> Scenario:
    """lc-direct-gap-lead-accel with p's leader pm1 (in no plan) braking at its full decel
    for 4 s from t = 1 s: the constant model's assumption (traffic outside the plan keeps
    its speed) fails, written down as a script (the braking model allows it)."""
    doc = json.loads((CORPUS / "lc-direct-gap-lead-accel.json").read_text())
    for v in doc["vehicles"]:
        if v["id"] == "pm1":
            v["actions"] = [{"t": 1.0, "accel": -float(DEFAULT.types[v["type"]].decel), "for": 4.0}]
    return validate(doc, "<braking-leader>")


@pytest.fixture(scope="module")
def rp():
    with Replayer() as r:
        yield r


def run_spied(rp: Replayer, scn: Scenario, controller: str, monkeypatch: pytest.MonkeyPatch,
              override: Any = None) -> tuple[dict[str, Any], list[MergeState]]:
    """The replay and every state the controller was handed (``override``: the first
    decision, followed under the runtime shield)."""
    import mergeproof.scenarios.replay_run as replay_run

    real, states = replay_run.decide, []

    def spy(state: MergeState, ctl: str, P: Any) -> Any:
        states.append(state)
        return real(state, ctl, P)

    monkeypatch.setattr(replay_run, "decide", spy)
    return rp.run(scn, controller, plan_override=override, guard=override is not None), states


def test_shield_intervention_on_a_scripted_braking_leader(
    rp: Replayer, monkeypatch: pytest.MonkeyPatch
) -> None:
    scn = braking_leader()
    res, states = run_spied(rp, scn, "reference", monkeypatch)
    # The shield's monitor fires once, in the state at 2.7 s: the plan's room (Ref-14)
    # absorbs pm1's braking for 1.7 s, then p's planned command no longer keeps Safe_ρ
    # behind it; p brakes at b_f, the plan is handed back.
    assert res["shield"] == [{"t": 2.7, "vehicle": "p", "reason": "monitor"}]
    decisions = res["decisions"]
    first = {"t": 0.0, "vehicle": "R", "path": ["lc.direct", "gap.lead_accel"], "in_domain": True}
    assert decisions[0] == first
    # R is asked again one second after the hand-back and takes the gap as it is then.
    assert decisions[1]["t"] == pytest.approx(2.7 + 1.0) and decisions[1]["path"] == ["gap.accept"]
    assert [d["t"] for d in decisions] == sorted({d["t"] for d in decisions})
    assert all(d["vehicle"] == "R" for d in decisions)
    # The result's path ends in the last decision (identical consecutive ones named once).
    last = decisions[-1]["path"]  # empty when no mainline vehicle is left to cooperate with
    assert not last or res["path"][-len(last):] == last
    # in_domain is strategies.domain.in_domain of the very state handed to the controller.
    assert len(states) == len(decisions)
    assert [d["in_domain"] for d in decisions] == [in_domain(s, scn.world()) for s in states]
    assert all(s.fixed == frozenset({"pm1"}) for s in states)
    # Since the whole-state check R finds no later plan before the horizon: it waits (no_merge,
    # issue 10's gap acceptance is the merge for it); what matters here is that nothing collides.
    assert res["verdict"] in ("safe", "no_merge") and res["collisions"] == [] and res["gap_violations"] == []


def test_paper_follows_blind_and_collides(rp: Replayer) -> None:
    res = rp.run(braking_leader(), "paper")
    assert res["shield"] == []
    only = {"t": 0.0, "vehicle": "R", "path": ["ramp.adjust"], "in_domain": True}
    assert res["decisions"] == [only]
    assert {"collider": "p", "victim": "pm1"}.items() <= res["collisions"][0].items()


def test_no_controller_no_decisions(rp: Replayer) -> None:
    res = rp.run(braking_leader(), "none")
    assert res["decisions"] == [] and res["shield"] == []


def veh(id: str, lane: str, x: float, v: float, type: str = "CAV") -> dict[str, Any]:
    return {"id": id, "type": type, "lane": lane, "x": x, "v": v}


def built(name: str, vehicles: list[dict[str, Any]]) -> Scenario:
    return validate({"format": "mergeproof.scenario/1", "name": name, "horizon": 40.0, "target": "R",
                     "vehicles": vehicles}, f"<{name}>")


def test_entry_intervention_names_the_changer(rp: Replayer, monkeypatch: pytest.MonkeyPatch) -> None:
    """The lane-change scenario of test_replay_engine: pm1's planned change to the inner
    lane (due at 14.7 s) fails the shield's entry condition, read in the state one step
    before (pp1, overtaking on the inner lane, would be its new follower): not made."""
    scn = built("intruder", [veh("qp1", "inner", -699.0, 17.0), veh("pm1", "outer", -280.8975, 19.125),
                             veh("p", "outer", -287.3, 17.0), veh("pp1", "outer", -385.0, 25.5),
                             veh("R", "ramp", -143.0, 11.0, "CAT")])
    # The whole-state check refuses this plan now; followed under the shield all the same,
    # the entry check still stops pm1's change in front of the overtaking pp1.
    from mergeproof.scenarios.replay_run import merge_state
    from mergeproof.strategies.arith import FLOAT
    from mergeproof.strategies.controllers import decide
    from mergeproof.strategies.state import Vehicle, neighbourhood
    state = merge_state("R", [Vehicle(v.id, v.type, v.lane, v.x, v.v) for v in scn.vehicles], scn.world())
    local = decide(FLOAT, scn.world(), neighbourhood(state, next(v for v in state.outer if v.id == "pm1")),
                   "reference")
    assert local is not None and local.path == ("lc.direct", "gap.no_leader")
    res, states = run_spied(rp, scn, "reference", monkeypatch, local)
    assert res["shield"] == [{"t": 14.6, "vehicle": "pm1", "reason": "entry"}]
    assert res["decisions"][0]["path"] == ["lc.direct", "gap.no_leader"]
    # re-asked REPLAN_PERIOD after the state the hand-back was read in (14.6 s)
    assert res["decisions"][1]["t"] == pytest.approx(15.6)
    # the override is the first decision; the controller made the others
    assert [d["in_domain"] for d in res["decisions"][1:]] == [in_domain(s, scn.world()) for s in states]
    assert all(s.fixed == frozenset() for s in states)


def test_override_counts_as_the_first_decision(rp: Replayer) -> None:
    from mergeproof.strategies.kinematics import Trajectory
    from mergeproof.strategies.plan import Plan, VehiclePlan

    scn = built("override", [veh("R", "ramp", 20.0, 20.0, "CAT")])
    merge = VehiclePlan("R", "CAT", "ramp", Trajectory(20.0, 20.0, ((0.0, 0.0),)), 1.25, "outer")
    res = rp.run(scn, "reference", plan_override=Plan("test", ("test",), True, (merge,)))
    (d,) = res["decisions"]
    assert d["t"] == 0.0 and d["path"] == ["test"] and d["vehicle"] == "R"
    assert res["shield"] == []  # the shield leaves an override alone (no ``guard``)


def test_shield_survives_a_lane_change_planned_after_the_horizon(rp: Replayer) -> None:
    """A state of benchmarks/braking_replays.py (seed 0, scenario 13): a planned lane change
    falls after the horizon while a vehicle outside the plan changes lanes.  Ref-12's old
    monitor indexed the plan's samples past their end; the replay runs to its verdict."""
    doc = json.loads((Path(__file__).parent / "data" / "late-lane-change.json").read_text())
    res = rp.run(validate(doc, "<late-change>"), "reference")
    assert res["collisions"] == [] and res["verdict"] in ("safe", "no_merge")
    assert len(res["decisions"]) >= 1

