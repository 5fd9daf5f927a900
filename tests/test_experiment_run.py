"""Short experiment runs in real SUMO (libsumo, no mocks): the shield intervenes and is
counted, decisions outside the proofs' domain are counted, the summary is deterministic;
the measurements of a run (total delay, braking beyond Table 1, ssm conflicts) on hand-made
inputs and on real runs."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path
from typing import Any

import pytest
from mergeproof.scenarios.experiment import SHIELD_REASONS, TIMING_KEYS, RunSpec, run
from mergeproof.scenarios.experiment.measure import origin_of
from mergeproof.scenarios.experiment.ssm import TTC_MAX, conflicts
from mergeproof.scenarios.experiment.totals import Outcome, total_delay
from mergeproof.scenarios.traffic import Demand, departures

# 1400 veh/h/lane and 600 veh/h on the ramp, seed 1, 60 s warm-up + 240 s: plans are
# adopted and merge, and planned vehicles' Safe_ρ fails against vehicles ahead, so the
# shield must brake them (measured: 53 adopted, 48 merged by plan, 16 monitor hand-backs).
# Every vehicle carries SUMO's ssm device (``ssm_conflicts``).
SPEC = RunSpec(1400, 600, "preemptive", 1, 60.0, 240.0, ssm=True)


def _bytes(res: dict[str, Any]) -> bytes:
    return json.dumps({k: v for k, v in res.items() if k not in TIMING_KEYS}, sort_keys=True).encode()


@pytest.fixture(scope="module")
def runs() -> tuple[dict[str, Any], dict[str, Any]]:
    return run(SPEC), run(SPEC)


@pytest.fixture(scope="module")
def plain() -> dict[str, Any]:
    """SPEC without the ssm device."""
    return run(replace(SPEC, ssm=False))


@pytest.mark.sumo
def test_shield_counts_are_consistent(runs: tuple[dict[str, Any], dict[str, Any]]) -> None:
    """With plans that leave the shield its room (Ref-14) this run needs no intervention;
    that the shield does intervene, hand back and release is shown on scripted states in
    ``test_experiment_shield``.  Here: the counts are there and agree with each other."""
    a, _ = runs
    c = a["control"]
    assert a["collisions"] == []
    assert list(c["shield"]) == list(SHIELD_REASONS)
    # Every hand-back has at least one reason (one per vehicle that triggered it);
    # release_held is a release, not a hand-back.
    assert c["handed_back"] <= sum(v for k, v in c["shield"].items() if k != "release_held")
    if c["shield"]["monitor"] + c["shield"]["outside_invariant"]:
        assert c["shield_brake_steps"] >= 1  # the response to a failed monitor is braking
    assert c["adopted"] >= 1 and c["merged_plan"] >= 1  # plans still merge ramp vehicles
    assert c["max_divergence_m"] < 0.05  # SUMO executed the plans it was not told to leave
    n_ramp = c["merged_plan"]
    assert sum(c["merged_paths"].values()) == n_ramp  # every merge on an adopted plan (merge.proved)
    assert c["unplanned_merges"] == 0
    assert n_ramp >= a["ramp_n"]  # every measured ramp vehicle merged by a counted mechanism


@pytest.mark.sumo
def test_out_of_domain_counts(runs: tuple[dict[str, Any], dict[str, Any]]) -> None:
    c = runs[0]["control"]
    assert c["decisions"] > 0
    assert 0 <= c["out_of_domain"] <= c["decisions"]
    assert 0 <= c["adopted_out_of_domain"] <= min(c["adopted"], c["out_of_domain"])
    assert c["adopted"] + c["fallback"] == c["decisions"]
    assert runs[0]["domain_time_s"] >= 0.0


@pytest.mark.sumo
def test_same_seed_same_summary_bytes(runs: tuple[dict[str, Any], dict[str, Any]]) -> None:
    a, b = runs
    assert _bytes(a) == _bytes(b)
    other = run(RunSpec(1000, 300, "preemptive", 1, 60.0, 60.0))
    assert _bytes(other) != _bytes(a)  # the comparison can fail


# --- measurements on hand-made inputs -------------------------------------------------------

SSM_LOG = """<?xml version="1.0" encoding="UTF-8"?>
<SSMLog>
    <conflict begin="70.00" end="80.00" ego="o1" foe="o2">
        <minTTC time="72.00" position="0,0" type="2" value="1.20" speed="4.0"/>
    </conflict>
    <conflict begin="70.00" end="80.00" ego="o2" foe="o1">
        <minTTC time="72.00" position="0,0" type="3" value="1.20" speed="0.0"/>
    </conflict>
    <conflict begin="90.00" end="95.00" ego="r1" foe="o3">
        <minTTC time="91.00" position="0,0" type="7" value="0.80" speed="3.0"/>
    </conflict>
    <conflict begin="10.00" end="20.00" ego="o4" foe="o5">
        <minTTC time="12.00" position="0,0" type="2" value="0.50" speed="3.0"/>
    </conflict>
    <conflict begin="100.00" end="110.00" ego="o6" foe="o7">
        <minTTC time="101.00" position="0,0" type="2" value="1.50" speed="3.0"/>
    </conflict>
    <conflict begin="100.00" end="110.00" ego="o8" foe="o9">
        <minTTC time="NA" position="NA" type="NA" value="NA" speed="NA"/>
    </conflict>
</SSMLog>
"""


def test_ssm_conflicts_parsing(tmp_path: Path) -> None:
    """Each pair once (ego and foe swapped), only minTTC < 1.5 s inside [begin, end), NA skipped."""
    path = tmp_path / "ssm.xml"
    path.write_text(SSM_LOG, encoding="utf-8")
    c = conflicts(path, 60.0, 300.0, {"r1"})
    # o1/o2 once; r1/o3 (controlled, merging type); o4/o5 before the window; o6/o7 at 1.5 s (not < 1.5)
    assert c == {"conflicts": 2, "controlled": 1, "other": 1, "following": 1, "merging": 1, "min_ttc": 0.8}
    assert conflicts(path, 0.0, 300.0, set())["conflicts"] == 3
    assert conflicts(tmp_path / "missing.xml", 0.0, 1.0, set())["conflicts"] == 0


def test_total_delay_by_hand() -> None:
    """Two measured mainline vehicles, one unfinished, one unserved; one unfinished ramp vehicle."""
    d = Outcome(
        scheduled={"o1": 100.0, "o2": 110.0, "o3": 120.0, "o4": 130.0, "r1": 100.0},
        section_delay={"o1": 2.0, "o2": 4.0},
        depart_delay={"o1": 1.0, "o2": 3.0, "o3": 5.0, "r1": 0.0},
        pending=frozenset({"o4"}), t_stop=200.0, t_in={"o3": 150.0, "r1": 110.0},
        t_min={"main": 55.8, "ramp": 44.4})
    t = total_delay(d, origin_of)
    m = t["main"]
    assert (m["measured"], m["unfinished"], m["unserved"]) == (2, 1, 1)
    assert m["delay"] == pytest.approx(3.0) and m["insertion_delay"] == pytest.approx(2.0)
    assert m["total"] == pytest.approx(5.0) and m["unserved_wait"] == pytest.approx(70.0)
    # lower bound: (3 + 7 + [5 + max(0, 200 − 150 − 55.8)] + 70) / 4 = 85 / 4
    assert m["total_with_unserved"] == pytest.approx(85.0 / 4)
    r = t["ramp"]
    assert (r["measured"], r["unfinished"], r["unserved"]) == (0, 1, 0)
    assert r["total_with_unserved"] == pytest.approx(200.0 - 110.0 - 44.4)


# --- measurements on real runs --------------------------------------------------------------


@pytest.mark.sumo
def test_ssm_device_leaves_the_run_unchanged(runs: tuple[dict[str, Any], dict[str, Any]],
                                             plain: dict[str, Any]) -> None:
    """The device only observes: every measurement but the conflicts is the same without it."""
    a = runs[0]
    skip = (*TIMING_KEYS, "spec", "ssm_conflicts")
    assert "ssm_conflicts" in a and "ssm_conflicts" not in plain
    assert {k: v for k, v in a.items() if k not in skip} == {k: v for k, v in plain.items() if k not in skip}


@pytest.mark.sumo
def test_ssm_conflicts_of_a_real_run(runs: tuple[dict[str, Any], dict[str, Any]]) -> None:
    c = runs[0]["ssm_conflicts"]
    assert c["conflicts"] == c["controlled"] + c["other"]
    assert c["following"] + c["merging"] <= c["conflicts"]
    if c["conflicts"]:
        assert c["min_ttc"] is not None and 0.0 <= c["min_ttc"] < TTC_MAX
    else:
        assert c["min_ttc"] is None


@pytest.mark.sumo
def test_hard_braking_and_controlled_vehicles(runs: tuple[dict[str, Any], dict[str, Any]]) -> None:
    a = runs[0]
    h = a["hard_braking"]
    # The same events as emergency_braking, split by who braked.
    assert h["controlled"] + h["other"] == a["emergency_braking"]
    assert h["controlled_vehicles"] <= h["controlled"] and h["other_vehicles"] <= h["other"]
    for who in ("controlled", "other"):
        if h[who]:
            assert h[f"{who}_max_decel"] > 4.0  # beyond Table 1 decel (CAT 4.0, CAV 4.5 m/s²)
    n_ramp = sum(1 for d in departures(Demand(SPEC.mainline, SPEC.ramp, SPEC.warmup + SPEC.duration,
                                              SPEC.seed, SPEC.truck_share)) if d.origin == "ramp")
    assert a["controlled_vehicles"] >= n_ramp
    cooperative = {p for p in a["control"]["paths"] if p.split("/")[0] != "gap.accept"}
    if cooperative:  # a cooperative plan puts mainline vehicles under control too
        assert a["controlled_vehicles"] > n_ramp


@pytest.mark.sumo
def test_total_delay_of_a_real_run(runs: tuple[dict[str, Any], dict[str, Any]]) -> None:
    a = runs[0]
    for o in ("main", "ramp"):
        t = a["total_delay"][o]
        assert t["measured"] == a[f"{o}_n"]  # the vehicles of the Eq (33) delay
        if t["measured"]:
            assert t["delay"] == pytest.approx(a[f"{o}_delay"])
            assert t["total"] == pytest.approx(t["delay"] + t["insertion_delay"])
            assert t["insertion_delay"] >= 0.0
        assert t["unserved"] <= a["pending_end"]


@pytest.mark.sumo
def test_a_vehicle_handed_back_close_to_its_leader_is_not_braked_hard_by_idm() -> None:
    # 1000/300, seed 0: r34, handed back by the shield 3.9 m behind its leader at 26 m/s,
    # braked at 9 m/s² in its first IDM step while its relaxed τ waited for the step's end;
    # r39 (15 m, closing at 0.9 m/s) at 7.7 m/s² with its full τ (bookkeeping.relax).
    res = run(RunSpec(1000, 300, "preemptive", 0, 300.0, 300.0))
    assert res["collisions"] == []
    assert res["control"]["shield"]["monitor"] >= 1  # the hand-backs still happen
    assert res["hard_braking"]["controlled"] == 0, res["hard_braking"]


@pytest.mark.sumo
def test_a_ramp_vehicle_released_on_the_acceleration_lane_is_not_braked_hard() -> None:
    # 1000/500, seed 0: r25 (a CAT), released 12 m behind r24 when both merges were refused,
    # braked at 4.4 m/s² under IDM (CAT decel 4.0); later ones up to 9 m/s², for the lane
    # end or a ramp vehicle stopping ahead.  They now follow fallback (driver.release).
    res = run(RunSpec(1000, 500, "preemptive", 0, 300.0, 300.0))
    assert res["collisions"] == []
    assert res["control"]["handed_back"] >= 1  # hand-backs still happen
    assert res["hard_braking"]["controlled"] == 0, res["hard_braking"]
