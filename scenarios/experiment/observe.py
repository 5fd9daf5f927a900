"""What the experiment reads of SUMO each step: the subscribed variables and the
vehicles per logical lane (SPEC §1 coordinates)."""

from __future__ import annotations

from typing import Any

# libsumo variable ids (tc.VAR_SPEED, VAR_LANE_ID, VAR_LANEPOSITION, VAR_FUELCONSUMPTION):
# the ids, not the ``traci.constants`` module, so nothing here imports SUMO.
SPEED, LANE, POS, FUEL = 0x40, 0x51, 0x56, 0x65
SUBSCRIBED = (LANE, POS, SPEED, FUEL)

Results = dict[str, dict[int, Any]]  # vehicle id -> subscribed variable -> value
LaneMap = dict[str, tuple[int, float]]  # SUMO lane id -> (logical lane index, x offset)
Rows = list[list[tuple[float, str]]]  # per logical lane (ramp, outer, inner): (x, id) sorted by x


def position(res: Results, lane_map: LaneMap, vid: str) -> tuple[int, float]:
    """(logical lane index, x of the front bumper) of ``vid``."""
    r = res[vid]
    li, off = lane_map[r[LANE]]
    return li, r[POS] + off


def lanes(res: Results, lane_map: LaneMap) -> Rows:
    """Vehicles per logical lane (ramp, outer, inner), sorted by x (ties by id: the
    order is deterministic)."""
    rows: Rows = [[], [], []]
    for vid, r in res.items():
        li, off = lane_map[r[LANE]]
        rows[li].append((r[POS] + off, vid))
    for row in rows:
        row.sort()
    return rows
