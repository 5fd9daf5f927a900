"""SPEC §4 ``actions`` in the scenario loader: every rule, one line each, and round trips."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
from mergeproof.scenarios.errors import InputError
from mergeproof.scenarios.scenario import Action, dumps, load, loads, save

SRC = "script.json"
O1 = 'vehicles[1] (id "o1").actions'  # a CAV on the outer lane
T1 = 'vehicles[3] (id "t1").actions'  # a CAT on the outer lane


def doc(actions: Any = None, *, who: str = "o1", horizon: float = 20.0, **top: Any) -> dict[str, Any]:
    vehicles: list[dict[str, Any]] = [
        {"id": "R", "type": "CAV", "lane": "ramp", "x": -150.0, "v": 16.0},
        {"id": "o1", "type": "CAV", "lane": "outer", "x": -120.0, "v": 22.0},
        {"id": "i1", "type": "CAV", "lane": "inner", "x": -100.0, "v": 25.0},
        {"id": "t1", "type": "CAT", "lane": "outer", "x": -300.0, "v": 20.0},
        {"id": "r2", "type": "CAT", "lane": "ramp", "x": -300.0, "v": 12.0},
    ]
    if actions is not None:
        next(v for v in vehicles if v["id"] == who)["actions"] = actions
    return {"format": "mergeproof.scenario/1", "name": "s", "horizon": horizon, "vehicles": vehicles, **top}


def rejected(obj: dict[str, Any], field: str, rule: str) -> None:
    """Through the loader (``loads``): one line naming the file, the vehicle and the rule."""
    with pytest.raises(InputError) as info:
        loads(json.dumps(obj), SRC)
    err = info.value
    assert (err.file, err.field) == (SRC, field), str(err)
    assert rule in err.rule, str(err)
    assert str(err) == f"{SRC}: {field}: {err.rule}" and "\n" not in str(err)


# --- valid scripts -------------------------------------------------------------------


def test_spec_example_loads() -> None:
    scn = loads(json.dumps(doc([{"t": 3.0, "accel": -4.5, "for": 2.0}, {"t": 9.0, "lane": "inner"}])), SRC)
    assert scn.vehicle("o1").actions == (Action(3.0, accel=-4.5, duration=2.0), Action(9.0, lane="inner"))
    assert scn.scripted == frozenset({"o1"})
    assert scn.vehicle("i1").actions == ()


def test_back_to_back_windows_and_lane_changes_there_and_back() -> None:
    # 0.1 + 0.2 ends exactly where 0.3 begins (decimal, not float, arithmetic).
    acts = [{"t": 0.1, "accel": 1.0, "for": 0.2}, {"t": 0.3, "accel": -4.5, "for": 19.7},
            {"t": 0.3, "lane": "inner"}, {"t": 5.0, "lane": "outer"}]
    scn = loads(json.dumps(doc(acts)), SRC)
    assert [a.lane for a in scn.vehicle("o1").actions] == [None, None, "inner", "outer"]


def test_limits_are_inclusive() -> None:
    loads(json.dumps(doc([{"t": 0.0, "accel": -4.0, "for": 1.0}, {"t": 1.0, "accel": 1.5, "for": 19.0}],
                         who="t1")), SRC)
    loads(json.dumps(doc([{"t": 0, "accel": 2.5, "for": 20}])), SRC)  # ends at the horizon


def test_ramp_vehicle_other_than_the_target_may_brake() -> None:
    scn = loads(json.dumps(doc([{"t": 1.0, "accel": -1.0, "for": 2.0}], who="r2")), SRC)
    assert scn.scripted == frozenset({"r2"}) and scn.target == "R"


def test_round_trip_keeps_actions(tmp_path: Path) -> None:
    acts = [{"t": 3.0, "accel": -4.5, "for": 2.0}, {"t": 9.0, "lane": "inner"}, {"t": 12.5, "lane": "outer"}]
    scn = loads(json.dumps(doc(acts)), SRC)
    text = dumps(scn)
    row = json.loads(text)["vehicles"][1]
    assert row["actions"] == acts and list(row) == ["id", "type", "lane", "x", "v", "actions"]
    assert "actions" not in json.loads(text)["vehicles"][0]  # only scripted vehicles carry the key
    assert loads(text, "x") == scn and dumps(loads(text, "x")) == text
    path = tmp_path / "s.json"
    save(scn, path)
    assert load(path) == scn and path.read_text() == text


def test_unscripted_file_bytes_unchanged() -> None:
    # A vehicle without a script is written exactly as before actions existed.
    text = dumps(loads(json.dumps(doc()), SRC))
    assert '{"id": "o1", "type": "CAV", "lane": "outer", "x": -120.0, "v": 22.0},' in text


# --- one test per rule ---------------------------------------------------------------


def test_actions_not_a_list() -> None:
    rejected(doc({"t": 1.0, "lane": "inner"}), O1, "must be a list, not an object")


def test_action_not_an_object() -> None:
    rejected(doc([3.0]), f"{O1}[0]", "must be an object, not a number")


def test_unknown_key() -> None:
    rejected(doc([{"t": 1.0, "accel": -1.0, "for": 1.0, "speed": 3.0}]), f"{O1}[0].speed", "unknown key")


def test_t_missing() -> None:
    rejected(doc([{"accel": -1.0, "for": 1.0}]), f"{O1}[0].t", "missing required field")


def test_t_mistyped() -> None:
    rejected(doc([{"t": "3", "lane": "inner"}]), f"{O1}[0].t", "must be a number, not a string")


def test_t_not_finite() -> None:
    text = json.dumps(doc([{"t": 0.0, "lane": "inner"}])).replace('"t": 0.0', '"t": NaN')
    with pytest.raises(InputError) as info:
        loads(text, SRC)
    assert info.value.field == f"{O1}[0].t" and "finite" in info.value.rule


@pytest.mark.parametrize("t", [-0.5, 20.0, 25.0])
def test_t_outside_horizon(t: float) -> None:
    rejected(doc([{"t": t, "lane": "inner"}]), f"{O1}[0].t", "must be >= 0 and < horizon = 20 s")


def test_not_sorted() -> None:
    rejected(doc([{"t": 5.0, "lane": "inner"}, {"t": 2.0, "accel": -1.0, "for": 1.0}]), f"{O1}[1].t",
             "sorted by t")


@pytest.mark.parametrize(("who", "accel", "shown"), [
    ("o1", -4.6, "[-4.5, 2.5] m/s² of a CAV"), ("o1", 2.6, "[-4.5, 2.5]"),
    ("t1", -4.5, "[-4, 1.5] m/s² of a CAT"), ("t1", 2.5, "[-4, 1.5]"),
])  # fmt: skip
def test_accel_outside_type_limits(who: str, accel: float, shown: str) -> None:
    where = O1 if who == "o1" else T1
    rejected(doc([{"t": 1.0, "accel": accel, "for": 1.0}], who=who), f"{where}[0].accel", shown)


@pytest.mark.parametrize("dur", [0.0, -1.0])
def test_for_not_positive(dur: float) -> None:
    rejected(doc([{"t": 1.0, "accel": -1.0, "for": dur}]), f"{O1}[0].for", "must be > 0 s")


def test_window_past_horizon() -> None:
    rejected(doc([{"t": 19.0, "accel": -1.0, "for": 1.5}]), f"{O1}[0].for", "runs past the horizon")


@pytest.mark.parametrize("missing", ["accel", "for"])
def test_window_half_given(missing: str) -> None:
    act = {"t": 1.0, "accel": -1.0, "for": 1.0}
    del act[missing]
    rejected(doc([act]), f"{O1}[0].{missing}", "missing required field")


def test_windows_overlap() -> None:
    acts = [{"t": 1.0, "accel": -1.0, "for": 2.0}, {"t": 2.5, "lane": "inner"},
            {"t": 2.9, "accel": 1.0, "for": 1.0}]
    rejected(doc(acts), f"{O1}[2].t",
             "acceleration windows overlap: starts at 2.9 s, before actions[0] ends at 3 s")


def test_lane_not_a_mainline_lane() -> None:
    rejected(doc([{"t": 1.0, "lane": "ramp"}]), f"{O1}[0].lane", "must be one of outer, inner")


def test_lane_not_adjacent() -> None:
    rejected(doc([{"t": 1.0, "lane": "outer"}]), f"{O1}[0].lane", "so lane must be inner")
    # after a change to inner the adjacent lane is outer again
    rejected(doc([{"t": 1.0, "lane": "inner"}, {"t": 2.0, "lane": "inner"}]), f"{O1}[1].lane",
             "the vehicle is in inner at t = 2 s, so lane must be outer")


def test_lane_action_on_the_ramp() -> None:
    rejected(doc([{"t": 1.0, "lane": "outer"}], who="r2"), 'vehicles[4] (id "r2").actions[0].lane',
             "between outer and inner only")


def test_cat_may_not_go_inner() -> None:
    rejected(doc([{"t": 1.0, "lane": "inner"}], who="t1"), f"{T1}[0].lane",
             "a CAT may not use the inner lane")


def test_accel_and_lane_together() -> None:
    rejected(doc([{"t": 1.0, "accel": -1.0, "for": 1.0, "lane": "inner"}]), f"{O1}[0]", "not both")
    rejected(doc([{"t": 1.0, "for": 1.0, "lane": "inner"}]), f"{O1}[0]", "not both")


def test_neither_accel_nor_lane() -> None:
    rejected(doc([{"t": 1.0}]), f"{O1}[0]", "needs accel and for")


def test_target_may_not_be_scripted() -> None:
    rule = "the target ramp vehicle (the one the controller plans for) may not be scripted"
    # the default target (the ramp vehicle with the largest x), and a target named explicitly
    brake = [{"t": 1.0, "accel": -1.0, "for": 1.0}]
    rejected(doc(brake, who="R"), 'vehicles[0] (id "R").actions', rule)
    rejected(doc(brake, who="R", target="R"), 'vehicles[0] (id "R").actions', rule)
    scn = loads(json.dumps(doc([{"t": 1.0, "accel": -1.0, "for": 1.0}], who="R", target="r2")), SRC)
    assert scn.target == "r2" and scn.scripted == frozenset({"R"})


def test_cli_replay_of_a_bad_script_exits_2(tmp_path: Path) -> None:
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(doc([{"t": 1.0, "accel": -6.0, "for": 1.0}])))
    exe = Path(sys.executable).with_name("mergeproof")
    proc = subprocess.run([str(exe), "replay", str(path)], capture_output=True, text=True, check=False)
    assert proc.returncode == 2
    assert proc.stdout == ""
    (line,) = proc.stderr.splitlines()
    assert line == (f"mergeproof: error: {path}: {O1}[0].accel: must be in [-decel, accel] = "
                    "[-4.5, 2.5] m/s² of a CAV (Table 1), not -6")
