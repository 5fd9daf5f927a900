"""The lanes the roadside unit holds in its zone (``scenarios.experiment.bookkeeping.hold_lanes``):
released past the zone, counted if a held vehicle changes lanes on no plan; and in a real
SUMO run none does."""

from __future__ import annotations

from typing import Any

import pytest
from mergeproof.scenarios.experiment import RunSpec, run
from mergeproof.scenarios.experiment.bookkeeping import hold_lanes
from mergeproof.scenarios.experiment.decide import MAIN_ZONE_HI
from mergeproof.scenarios.experiment.stats import ControlStats
from mergeproof.scenarios.replay import LC_MODE_DEFAULT


class Held:
    """The part of ``driver.Preemptive`` ``hold_lanes`` reads and writes."""

    def __init__(self, held: set[str], owner: set[str]) -> None:
        self.held, self.owner, self.lane_of, self.stats = held, dict.fromkeys(owner), {}, ControlStats()


class Modes:
    """Records the lane-change modes set, as libsumo's ``vehicle`` would apply them."""

    def __init__(self) -> None:
        self.modes: dict[str, int] = {}

    def setLaneChangeMode(self, vid: str, mode: int) -> None:  # noqa: N802 (libsumo's name)
        self.modes[vid] = mode


def test_held_vehicles_are_released_past_the_zone_and_unplanned_changes_counted() -> None:
    ctl, api = Held({"a", "b", "p"}, owner={"p"}), Modes()
    hold_lanes(ctl, api, [[], [(10.0, "a"), (MAIN_ZONE_HI + 1, "b")], [(20.0, "p")]])  # type: ignore[arg-type]
    assert api.modes == {"b": LC_MODE_DEFAULT} and ctl.held == {"a", "p"}
    hold_lanes(ctl, api, [[], [(30.0, "p")], [(40.0, "a")]])  # type: ignore[arg-type]
    assert ctl.stats.zone_lane_changes == 1  # a moved on its own; p on its plan
    assert api.modes == {"b": LC_MODE_DEFAULT}


@pytest.mark.sumo
def test_no_vehicle_changes_lanes_in_the_zone_on_its_own() -> None:
    res: dict[str, Any] = run(RunSpec(1000, 300, "preemptive", 0, 60.0, 120.0))
    assert res["collisions"] == []
    assert res["control"]["zone_lane_changes"] == 0
    assert res["control"]["merged_plan"] >= 1
