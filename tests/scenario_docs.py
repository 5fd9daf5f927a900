"""Shared builders for the scenario-format tests (``test_scenario_format``, ``test_scenario_text``):
a valid SPEC §4 document and the assertion that a document is refused for one field and rule."""

from __future__ import annotations

from typing import Any

import pytest
from mergeproof.scenarios.errors import InputError
from mergeproof.scenarios.scenario import FORMAT, validate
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
