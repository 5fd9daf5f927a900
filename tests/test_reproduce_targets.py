"""Issue 10's targets in the reproduction's README (``scenarios.reproduce_targets``): the
gap a ramp vehicle needs from rest, and each target's verdict from the data alone."""

from __future__ import annotations

from typing import Any

from mergeproof.scenarios.experiment.stops import takeable
from mergeproof.scenarios.reproduce_targets import gap_from_rest, targets
from mergeproof.strategies.params import DEFAULT


def test_gap_from_rest_is_the_boundary_of_takeable() -> None:
    for r_type in ("CAV", "CAT"):
        g = gap_from_rest(DEFAULT, r_type, "CAV", 26.5)
        x_f = g + float(DEFAULT.types[r_type].length)  # the follower's front bumper behind R at 0
        types = {"R": r_type, "f": "CAV"}
        assert takeable(DEFAULT, types, "R", 0.0, [(-x_f - 0.01, 26.5, "f")])
        assert not takeable(DEFAULT, types, "R", 0.0, [(-x_f + 0.5, 26.5, "f")])
    # Faster traffic needs a longer gap; a truck (A_R 1.5 m/s²) a longer one than a car.
    assert gap_from_rest(DEFAULT, "CAV", "CAV", 20.0) < gap_from_rest(DEFAULT, "CAV", "CAV", 26.5) \
        < gap_from_rest(DEFAULT, "CAT", "CAV", 26.5)
    assert gap_from_rest(DEFAULT, "CAV", "CAV", 26.5) > 100.0


def _imp(x: float) -> dict[str, Any]:
    ci = [x - 1, x + 1]
    return {"per_seed_mean": x, "per_seed_ci95": ci, "ratio_of_means": x, "ratio_ci95": ci}


def _doc(ramp_imp: float, hard: int, with_gap: int, pre_s: float) -> dict[str, Any]:
    stops = {"vehicles": 5, "seconds": 40.0, "with_gap_vehicles": with_gap,
             "with_gap_seconds": 0.7 * with_gap}
    rest = {"vehicles": 0, "seconds": 0.0, "with_gap_vehicles": 0, "with_gap_seconds": 0.0}
    row = {"mainline": 1000, "ramp": 300, "collisions": {"none": 0, "preemptive": 0},
           "mainline_delay": {"none": 3.0, "preemptive": 2.8, "improvement": _imp(6.0)},
           "ramp_delay": {"none": 4.0, "preemptive": 5.0, "improvement": _imp(ramp_imp)},
           "mainline_speed": {"none": 26.4, "preemptive": 26.5},
           "hard_braking": {"preemptive": {"controlled": hard, "controlled_max_decel": 5.0 if hard else 0.0}},
           "ramp_stops": {"none": rest, "preemptive": stops},
           "control": {"decisions": 300, "fail_reasons": {"cav.ramp_adjust: lane.end": 7}}}
    return {"rows": [row], "seeds": 1, "wall_s": 600.0,
            "run_seconds": {"none": {"mean_s": 4.0}, "preemptive": {"mean_s": pre_s}}}


def test_every_target_met_gives_no_mechanism() -> None:
    text = "\n".join(targets(_doc(ramp_imp=2.0, hard=0, with_gap=0, pre_s=7.0)))
    assert "**not met**" not in text and "Mechanisms" not in text
    assert text.count("| met |") == 7


def test_each_missed_target_is_named_with_its_mechanism() -> None:
    text = "\n".join(targets(_doc(ramp_imp=-25.0, hard=3, with_gap=2, pre_s=40.0)))
    assert text.count("**not met**") == 4  # ramp delay, stops, hard braking, cost ratio
    assert "- **Ramp delay.** 1000/300: 5 ramp vehicles at rest" in text
    assert "`cav.ramp_adjust: lane.end` (7 of 7)" in text
    assert "0.7 s per such vehicle" in text and "come and go between two decisions" in text
    assert "1000/300: 3 (up to 5.0 m/s²)" in text
    assert "10.0× (40.0 / 4.0 s per run)" in text and "makes 300 decisions on average" in text
