"""SPEC §4 scenario files: valid input and one test per malformed-input rule."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest
from mergeproof.scenarios.scenario import (
    FORMAT,
    ScenarioVehicle,
    dumps,
    load,
    loads,
    save,
    validate,
)
from mergeproof.strategies.params import DEFAULT
from scenario_docs import SRC, good, rejected, with_, without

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
