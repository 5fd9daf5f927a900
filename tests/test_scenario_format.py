"""SPEC §4 scenario files: every malformed-input rule, round trips, and a property test."""

from __future__ import annotations

import copy
import json
import math
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from mergeproof.scenarios.errors import InputError
from mergeproof.scenarios.scenario import (
    FORMAT,
    Scenario,
    ScenarioVehicle,
    dumps,
    load,
    loads,
    save,
    validate,
)
from mergeproof.strategies.params import DEFAULT

SRC = "case.json"
V_MAX = float(DEFAULT.v_max)


def good() -> dict[str, Any]:
    return {
        "format": FORMAT,
        "name": "gap-lead-accel-0001",
        "description": "free text",
        "horizon": 40.0,
        "target": "R",
        "params": {"S_safe": 1.24},
        "vehicles": [
            {"id": "R", "type": "CAT", "lane": "ramp", "x": -150.0, "v": 16.0},
            {"id": "o1", "type": "CAV", "lane": "outer", "x": -120.0, "v": 22.0},
            {"id": "i1", "type": "CAV", "lane": "inner", "x": -100.0, "v": 25.0},
        ],
        "expect": {"reference": "safe", "paper": "gap_violation"},
    }


def rejected(obj: object, field: str, rule: str) -> InputError:
    with pytest.raises(InputError) as info:
        validate(obj, SRC)
    err = info.value
    assert err.file == SRC
    assert err.field == field, str(err)
    assert rule in err.rule, str(err)
    text = str(err)
    assert SRC in text and "\n" not in text
    assert text == f"{SRC}: {err.field}: {err.rule}"
    return err


def with_(path: tuple[Any, ...], value: Any) -> dict[str, Any]:
    obj = good()
    node: Any = obj
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = value
    return obj


def without(*path: Any) -> dict[str, Any]:
    obj = good()
    node: Any = obj
    for key in path[:-1]:
        node = node[key]
    del node[path[-1]]
    return obj


# --- valid input -------------------------------------------------------------------


def test_spec_example_validates() -> None:
    scn = validate(good(), SRC)
    assert scn.name == "gap-lead-accel-0001"
    assert scn.target == "R"
    assert scn.vehicle("o1") == ScenarioVehicle("o1", "CAV", "outer", -120.0, 22.0)
    assert scn.world().S_safe == DEFAULT.S_safe
    assert scn.source == SRC
    with pytest.raises(KeyError):
        scn.vehicle("nobody")


def test_defaults() -> None:
    obj = without("target")
    del obj["horizon"], obj["description"], obj["params"], obj["expect"]
    obj["vehicles"].append({"id": "R2", "type": "CAV", "lane": "ramp", "x": -20.0, "v": 10.0})
    scn = validate(obj, SRC)
    assert scn.horizon == 40.0
    assert scn.description == ""
    assert scn.params == {} and scn.expect == {}
    # Default target: the ramp vehicle with the largest x.
    assert scn.target == "R2"


def test_params_override_world() -> None:
    scn = validate(with_(("params",), {"v_max": 30, "L_b": 150.5}), SRC)
    world = scn.world()
    assert float(world.v_max) == 30.0 and float(world.L_b) == 150.5
    assert isinstance(scn.params["v_max"], float)


def test_round_trip(tmp_path: Path) -> None:
    scn = validate(good(), SRC)
    text = dumps(scn)
    assert text.endswith("}\n")
    assert list(json.loads(text)) == [
        "format", "name", "description", "horizon", "target", "params", "vehicles", "expect",
    ]  # fmt: skip
    assert loads(text, "x") == scn
    assert dumps(loads(text, "x")) == text
    path = tmp_path / "sub" / "s.json"
    save(scn, path)
    assert path.read_text() == text
    again = load(path)
    assert again == scn and again.source == str(path)


def test_touching_vehicles_allowed() -> None:
    # o2's front bumper exactly at o1's rear bumper: a zero-length contact, not an overlap.
    obj = good()
    obj["vehicles"].append({"id": "o2", "type": "CAV", "lane": "outer", "x": -125.0, "v": 22.0})
    validate(obj, SRC)


def test_body_at_lane_start_allowed() -> None:
    validate(with_(("vehicles", 0, "x"), -393.0), SRC)  # CAT, 7 m: rear bumper at -400
    validate(with_(("vehicles", 0, "x"), 200.0), SRC)  # front bumper at L_b


# --- one test per rule -------------------------------------------------------------


def test_top_level_not_object() -> None:
    rejected([good()], "<root>", "must be a JSON object")


def test_unknown_top_key() -> None:
    rejected(with_(("extra",), 1), "extra", "unknown key")


def test_format_missing() -> None:
    rejected(without("format"), "format", "missing required field")


def test_format_wrong() -> None:
    rejected(with_(("format",), "mergeproof.scenario/2"), "format", FORMAT)


def test_name_missing() -> None:
    rejected(without("name"), "name", "missing required field")


def test_name_mistyped() -> None:
    rejected(with_(("name",), 7), "name", "must be a string")


def test_name_empty() -> None:
    rejected(with_(("name",), ""), "name", "non-empty")


def test_description_mistyped() -> None:
    rejected(with_(("description",), ["x"]), "description", "must be a string")


def test_horizon_mistyped() -> None:
    rejected(with_(("horizon",), "40"), "horizon", "must be a number")


def test_horizon_bool() -> None:
    rejected(with_(("horizon",), True), "horizon", "must be a number, not a boolean")


@pytest.mark.parametrize("value", [0, -1.0, 3600.5])
def test_horizon_range(value: float) -> None:
    rejected(with_(("horizon",), value), "horizon", "must be > 0 and <= 3600")


def test_horizon_max_allowed() -> None:
    assert validate(with_(("horizon",), 3600), SRC).horizon == 3600.0


def test_target_mistyped() -> None:
    rejected(with_(("target",), 1), "target", "must be a string")


def test_target_unknown() -> None:
    rejected(with_(("target",), "ghost"), "target", "names no vehicle")


def test_target_not_ramp() -> None:
    err = rejected(with_(("target",), "o1"), "target", "must name a ramp vehicle")
    assert "o1" in str(err)


def test_no_ramp_vehicle_for_default_target() -> None:
    obj = without("target")
    obj["vehicles"] = obj["vehicles"][1:]
    rejected(obj, "target", "no ramp vehicle")


def test_params_mistyped() -> None:
    rejected(with_(("params",), [1]), "params", "must be an object")


def test_params_unknown_key() -> None:
    rejected(with_(("params",), {"L_pos": 0.1}), "params.L_pos", "unknown key")


@pytest.mark.parametrize("value", [0, -2.0])
def test_params_not_positive(value: float) -> None:
    rejected(with_(("params",), {"S_safe": value}), "params.S_safe", "positive")


def test_params_not_number() -> None:
    rejected(with_(("params",), {"step": "0.1"}), "params.step", "must be a number")


def test_params_not_finite() -> None:
    rejected(with_(("params",), {"step": math.inf}), "params.step", "finite")


def test_params_inconsistent() -> None:
    rejected(with_(("params",), {"v_min": 30.0}), "params.v_min", "must not exceed v_max")


def test_vehicles_missing() -> None:
    rejected(without("vehicles"), "vehicles", "missing required field")


def test_vehicles_mistyped() -> None:
    rejected(with_(("vehicles",), {"R": {}}), "vehicles", "must be a list")


def test_vehicles_empty() -> None:
    rejected(with_(("vehicles",), []), "vehicles", "at least one vehicle")


def test_vehicle_not_object() -> None:
    rejected(with_(("vehicles", 1), "o1"), "vehicles[1]", "must be an object")


def test_vehicle_missing_id() -> None:
    rejected(without("vehicles", 1, "id"), "vehicles[1].id", "missing required field")


def test_vehicle_id_mistyped() -> None:
    rejected(with_(("vehicles", 1, "id"), 5), "vehicles[1].id", "must be a string")


def test_vehicle_missing_key() -> None:
    rejected(without("vehicles", 1, "v"), 'vehicles[1] (id "o1").v', "missing required field")


def test_vehicle_unknown_key() -> None:
    rejected(with_(("vehicles", 1, "a"), 0.0), 'vehicles[1] (id "o1").a', "unknown key")


def test_vehicle_bad_type() -> None:
    rejected(with_(("vehicles", 1, "type"), "BUS"), 'vehicles[1] (id "o1").type', "must be one of CAV, CAT")


def test_vehicle_bad_lane() -> None:
    rejected(with_(("vehicles", 1, "lane"), "left"), 'vehicles[1] (id "o1").lane', "must be one of")


def test_cat_in_inner_lane() -> None:
    rejected(with_(("vehicles", 2, "type"), "CAT"), 'vehicles[2] (id "i1").lane', "CAT may not use the inner")


def test_x_mistyped() -> None:
    rejected(with_(("vehicles", 1, "x"), "-120"), 'vehicles[1] (id "o1").x', "must be a number")


def test_x_bool() -> None:
    rejected(with_(("vehicles", 1, "x"), False), 'vehicles[1] (id "o1").x', "not a boolean")


@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf, 10**400])
def test_x_not_finite(value: float) -> None:
    rejected(with_(("vehicles", 1, "x"), value), 'vehicles[1] (id "o1").x', "finite")


def test_v_negative() -> None:
    err = rejected(with_(("vehicles", 1, "v"), -0.5), 'vehicles[1] (id "o1").v', "must be in [0, v_max")
    assert "km/h" not in str(err)


def test_v_above_vmax() -> None:
    # 200 km/h would be 55.6 m/s: above v_max either way, so no km/h hint.
    err = rejected(with_(("vehicles", 1, "v"), 200.0), 'vehicles[1] (id "o1").v', "must be in [0, v_max")
    assert "km/h" not in str(err)


def test_v_kmh_hint() -> None:
    err = rejected(with_(("vehicles", 1, "v"), 90), 'vehicles[1] (id "o1").v', "must be in [0, v_max")
    assert "(speeds are m/s; 90 looks like km/h)" in str(err)


def test_v_limit_follows_params_override() -> None:
    validate(with_(("params",), {"v_max": 40.0}) | {"vehicles": [good()["vehicles"][0] | {"v": 35.0}]}, SRC)
    obj = with_(("params",), {"v_max": 20.0, "v_min": 10.0, "v_ramp": 10.0})
    rejected(obj, 'vehicles[1] (id "o1").v', "v_max = 20")


def test_v_bool() -> None:
    rejected(with_(("vehicles", 1, "v"), True), 'vehicles[1] (id "o1").v', "not a boolean")


@pytest.mark.parametrize(
    ("index", "x"),
    [(1, -1000.5), (1, -996.0), (1, 700.5), (0, -396.0), (0, 200.5), (2, 701.0)],
)
def test_x_outside_network(index: int, x: float) -> None:
    obj = with_(("vehicles", index, "x"), x)
    vid = obj["vehicles"][index]["id"]
    rejected(obj, f'vehicles[{index}] (id "{vid}").x', "outside lane")


def test_x_outside_overridden_acceleration_lane() -> None:
    obj = with_(("params",), {"L_b": 100.0})
    obj["vehicles"][0]["x"] = 150.0
    rejected(obj, 'vehicles[0] (id "R").x', "outside lane ramp")


def test_duplicate_id() -> None:
    obj = good()
    obj["vehicles"].append({"id": "o1", "type": "CAV", "lane": "outer", "x": 0.0, "v": 22.0})
    rejected(obj, 'vehicles[3] (id "o1").id', "duplicate id (also vehicles[1])")


def test_overlap_same_lane() -> None:
    obj = good()
    obj["vehicles"].append({"id": "o2", "type": "CAV", "lane": "outer", "x": -124.0, "v": 22.0})
    err = rejected(obj, 'vehicles[3] (id "o2").x', 'overlaps vehicle "o1" in lane outer')
    assert "o2" in str(err)


def test_overlap_longer_follower() -> None:
    # A CAT whose body contains a shorter CAV's body entirely.
    obj = good()
    obj["vehicles"].append({"id": "R2", "type": "CAV", "lane": "ramp", "x": -151.0, "v": 10.0})
    rejected(obj, 'vehicles[3] (id "R2").x', 'overlaps vehicle "R"')


def test_no_overlap_across_lanes() -> None:
    obj = good()
    obj["vehicles"].append({"id": "i2", "type": "CAV", "lane": "inner", "x": -120.0, "v": 22.0})
    validate(obj, SRC)


def test_expect_mistyped() -> None:
    rejected(with_(("expect",), ["safe"]), "expect", "must be an object")


def test_expect_unknown_controller() -> None:
    rejected(with_(("expect",), {"oracle": "safe"}), "expect.oracle", "unknown key")


def test_expect_unknown_verdict() -> None:
    rejected(with_(("expect",), {"paper": "unsafe"}), "expect.paper", "must be one of safe, gap_violation")


# --- text and files ----------------------------------------------------------------


def test_json_syntax_error() -> None:
    with pytest.raises(InputError) as info:
        loads('{"format": ', SRC)
    assert info.value.field == "<json>"
    assert "line 1, column" in info.value.rule
    assert str(info.value).startswith(f"{SRC}: <json>: ")


@pytest.mark.parametrize("literal", ["NaN", "Infinity", "-Infinity"])
def test_nan_literal_rejected(literal: str) -> None:
    text = json.dumps(good()).replace('"v": 22.0', f'"v": {literal}')
    with pytest.raises(InputError) as info:
        loads(text, SRC)
    assert info.value.field == 'vehicles[1] (id "o1").v'
    assert f"must be a finite number, not {literal}" in info.value.rule


def test_huge_number_literal_rejected() -> None:
    text = json.dumps(good()).replace('"v": 22.0', '"v": 1e400')
    with pytest.raises(InputError, match="finite"):
        loads(text, SRC)


def test_duplicate_json_key() -> None:
    with pytest.raises(InputError) as info:
        loads('{"name": "a", "name": "b"}', SRC)
    assert info.value.field == "<json>" and "duplicate key" in info.value.rule


def test_deep_nesting() -> None:
    with pytest.raises(InputError) as info:
        loads("[" * 100000 + "]" * 100000, SRC)
    assert info.value.field == "<json>"


def test_unreadable_file(tmp_path: Path) -> None:
    missing = tmp_path / "nope.json"
    with pytest.raises(InputError) as info:
        load(missing)
    assert info.value.field == "<file>" and str(missing) in str(info.value)
    with pytest.raises(InputError) as info:
        load(tmp_path)  # a directory
    assert info.value.field == "<file>"


def test_not_utf8(tmp_path: Path) -> None:
    path = tmp_path / "bad.json"
    path.write_bytes(b'{"name": "\xff"}')
    with pytest.raises(InputError) as info:
        load(path)
    assert info.value.field == "<file>" and "UTF-8" in info.value.rule


def test_vehicle_id_with_newline_stays_one_line() -> None:
    # SUMO refuses the id itself (tests/test_scenario_check.py); the message stays one line.
    err = rejected(with_(("vehicles", 1, "id"), "o\n1"), "vehicles[1].id", 'contains "\\n"')
    assert "\n" not in str(err)


# --- property tests ----------------------------------------------------------------

LANE_EXTENT = {"ramp": (-400.0, 200.0), "outer": (-1000.0, 700.0), "inner": (-1000.0, 700.0)}
LENGTH = {"CAV": 5.0, "CAT": 7.0}
finite = st.floats(allow_nan=False, allow_infinity=False, width=64)


@st.composite
def lane_vehicles(draw: st.DrawFn, lane: str, prefix: str, min_size: int) -> list[dict[str, Any]]:
    """Vehicles placed back to front with non-negative gaps, so bodies never overlap."""
    start, end = LANE_EXTENT[lane]
    types = st.just("CAV") if lane == "inner" else st.sampled_from(["CAV", "CAT"])
    out: list[dict[str, Any]] = []
    rear = start
    for i in range(draw(st.integers(min_size, 4))):
        vtype = draw(types)
        gap = draw(st.floats(0.0, 300.0))
        x = rear + gap + LENGTH[vtype]
        if x > end:
            break
        v = draw(st.floats(0.0, V_MAX, allow_subnormal=False))  # SUMO cannot read subnormals back
        out.append({"id": f"{prefix}{i}", "type": vtype, "lane": lane, "x": x, "v": v})
        rear = x
    if len(out) < min_size:
        out.append({"id": f"{prefix}z", "type": "CAV", "lane": lane, "x": start + 5.0, "v": 0.0})
    return out


@st.composite
def scenario_docs(draw: st.DrawFn) -> dict[str, Any]:
    vehicles = (
        draw(lane_vehicles("ramp", "R", 1))
        + draw(lane_vehicles("outer", "o", 0))
        + draw(lane_vehicles("inner", "i", 0))
    )
    vehicles = draw(st.permutations(vehicles))
    doc: dict[str, Any] = {
        "format": FORMAT,
        "name": draw(st.text(min_size=1, max_size=20)),
        "vehicles": vehicles,
    }
    if draw(st.booleans()):
        doc["description"] = draw(st.text(max_size=30))
    if draw(st.booleans()):
        doc["horizon"] = draw(st.floats(1.0, 3600.0))  # at least one step (<= 1 s here)
    if draw(st.booleans()):
        doc["target"] = draw(st.sampled_from([v["id"] for v in vehicles if v["lane"] == "ramp"]))
    if draw(st.booleans()):
        doc["params"] = draw(
            st.fixed_dictionaries({}, optional={"S_safe": st.floats(0.1, 5.0),
                                     "step": st.integers(10, 1000).map(lambda ms: ms / 1000)})
        )
    if draw(st.booleans()):
        doc["expect"] = draw(
            st.dictionaries(
                st.sampled_from(["paper", "reference", "none"]),
                st.sampled_from(["safe", "gap_violation", "collision", "no_merge", "diverged"]),
            )
        )
    return doc


@settings(max_examples=150, deadline=None)
@given(scenario_docs())
def test_random_valid_scenarios_round_trip(doc: dict[str, Any]) -> None:
    scn = validate(doc, SRC)
    assert isinstance(scn, Scenario)
    text = dumps(scn)
    again = loads(text, SRC)
    assert again == scn
    assert dumps(again) == text
    assert scn.vehicle(scn.target).lane == "ramp"


json_values = st.recursive(
    st.none() | st.booleans() | finite | st.integers() | st.text(max_size=10),
    lambda inner: st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=5), inner, max_size=3),
    max_leaves=8,
)

# Values that are wrong wherever they are put (no field of a scenario accepts them).
always_bad = st.sampled_from([math.nan, math.inf, -math.inf, None])


def _paths(node: Any, prefix: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
    out: list[tuple[Any, ...]] = []
    items = node.items() if isinstance(node, dict) else enumerate(node) if isinstance(node, list) else []
    for key, value in items:
        out.append((*prefix, key))
        out.extend(_paths(value, (*prefix, key)))
    return out


def _set(doc: dict[str, Any], path: tuple[Any, ...], value: Any) -> None:
    node: Any = doc
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = value


def _delete(doc: dict[str, Any], path: tuple[Any, ...]) -> None:
    node: Any = doc
    for key in path[:-1]:
        node = node[key]
    del node[path[-1]]


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(scenario_docs(), st.data())
def test_random_corruptions_raise_input_error_only(doc: dict[str, Any], data: st.DataObject) -> None:
    corrupt = copy.deepcopy(doc)
    path = data.draw(st.sampled_from(_paths(corrupt)))
    # No field of a scenario, at any depth, may be NaN, infinite or null.
    bad = copy.deepcopy(corrupt)
    _set(bad, path, data.draw(always_bad))
    with pytest.raises(InputError):
        validate(bad, SRC)
    with pytest.raises(InputError):
        loads(json.dumps(bad), SRC)
    # Arbitrary replacement, deletion, or an extra key: valid or InputError, never a crash.
    action = data.draw(st.sampled_from(["replace", "delete", "extra"]))
    if action == "replace":
        _set(corrupt, path, data.draw(json_values))
    elif action == "delete":
        _delete(corrupt, path)
    else:
        corrupt["bogus"] = data.draw(json_values)
    try:
        scn = validate(corrupt, SRC)
    except InputError as err:
        assert SRC in str(err) and "\n" not in str(err)
    else:
        assert action != "extra"
        assert loads(dumps(scn), SRC) == scn


@settings(max_examples=200, deadline=None)
@given(st.text(max_size=200))
def test_garbage_text_raises_input_error_only(text: str) -> None:
    try:
        loads(text, SRC)
    except InputError as err:
        assert "\n" not in str(err)
