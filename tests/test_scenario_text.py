"""SPEC §4 scenario files as text and files (syntax, encodings, unreadable files) and the property test."""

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
    dumps,
    load,
    loads,
    validate,
)
from scenario_docs import SRC, V_MAX, good, rejected, with_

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
        while x - LENGTH[vtype] < rear:  # float rounding must not make touching bodies overlap
            x = math.nextafter(x, math.inf)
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
