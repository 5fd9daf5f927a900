"""What the experiment reads of SUMO each step: the subscribed variables and the
vehicles per logical lane (SPEC §1 coordinates)."""

from __future__ import annotations

from mergeproof.scenarios.replay_sumo import LANE, POS, SPEED, Results

# libsumo's VAR_FUELCONSUMPTION beside the replay's variables (the id, not the constants
# module: importing libsumo here would repoint SUMO_HOME, see ``replay_sumo``).
FUEL = 0x65
VARIABLES = (LANE, POS, SPEED, FUEL)  # what the experiment subscribes for every vehicle

LaneMap = dict[str, tuple[int, float]]  # SUMO lane id -> (logical lane index, x offset)
LaneRows = list[list[tuple[float, str]]]  # per logical lane (ramp, outer, inner): (x, id) sorted by x


def position(res: Results, lane_map: LaneMap, vid: str) -> tuple[int, float]:
    """(logical lane index, x of the front bumper) of ``vid``."""
    r = res[vid]
    li, off = lane_map[r[LANE]]
    return li, r[POS] + off


def lanes(res: Results, lane_map: LaneMap) -> LaneRows:
    """Vehicles per logical lane (ramp, outer, inner), sorted by x (ties by id: the
    order is deterministic)."""
    rows: LaneRows = [[], [], []]
    for vid, r in res.items():
        li, off = lane_map[r[LANE]]
        rows[li].append((r[POS] + off, vid))
    for row in rows:
        row.sort()
    return rows
