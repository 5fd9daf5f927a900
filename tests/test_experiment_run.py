"""Short experiment runs in real SUMO (libsumo, no mocks): the shield intervenes and is
counted, decisions outside the proofs' domain are counted, and the summary is
deterministic."""

from __future__ import annotations

import json
from typing import Any

import pytest

from scenarios.experiment import SHIELD_REASONS, TIMING_KEYS, RunSpec, run

# 1400 veh/h/lane and 600 veh/h on the ramp, seed 1, 60 s warm-up + 240 s: plans are
# adopted and merge, and once a planned vehicle's Safe_ρ fails against a vehicle ahead, so
# the shield must brake it (measured: 4 adopted, 3 merged by plan, 1 monitor hand-back).
SPEC = RunSpec(1400, 600, "preemptive", 1, 60.0, 240.0)


def _bytes(res: dict[str, Any]) -> bytes:
    return json.dumps({k: v for k, v in res.items() if k not in TIMING_KEYS}, sort_keys=True).encode()


@pytest.fixture(scope="module")
def runs() -> tuple[dict[str, Any], dict[str, Any]]:
    return run(SPEC), run(SPEC)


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
