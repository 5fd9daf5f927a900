"""Awkward scenario input (issue 11, item 8): each is one ``InputError`` naming the file,
the field and the rule — never a traceback, a hang, or a scenario SUMO then refuses."""

from __future__ import annotations

import json
from typing import Any

import pytest
from mergeproof.scenarios.errors import InputError
from mergeproof.scenarios.scenario import loads, validate
from mergeproof.scenarios.scenario_check import SUMO_ID_FORBIDDEN

SRC = "awkward.json"


def doc(**top: Any) -> dict[str, Any]:
    out: dict[str, Any] = {
        "format": "mergeproof.scenario/1",
        "name": "awkward",
        "vehicles": [
            {"id": "R", "type": "CAV", "lane": "ramp", "x": -50.0, "v": 15.0},
            {"id": "o1", "type": "CAV", "lane": "outer", "x": -120.0, "v": 22.0},
        ],
    }
    out.update(top)
    return out


def refused(text_or_obj: str | dict[str, Any], field: str, rule: str) -> InputError:
    with pytest.raises(InputError) as info:
        if isinstance(text_or_obj, str):
            loads(text_or_obj, SRC)
        else:
            validate(text_or_obj, SRC)
    err = info.value
    assert (err.file, err.field) == (SRC, field), str(err)
    assert rule in err.rule, str(err)
    assert "\n" not in str(err) and len(str(err)) < 400
    return err


@pytest.mark.parametrize("char", list(SUMO_ID_FORBIDDEN) + ["\x00", "\x7f", "\u2028"])
def test_vehicle_ids_sumo_rejects(char: str) -> None:
    obj = doc()
    obj["vehicles"][1]["id"] = f"o{char}1"
    refused(obj, "vehicles[1].id", "which SUMO does not accept in a vehicle id")


@pytest.mark.parametrize("vid", ["o.1", "o-1", "o_1", "o:1", "o#1", "o/1", "é1", "车1"])
def test_vehicle_ids_sumo_accepts(vid: str) -> None:
    obj = doc()
    obj["vehicles"][1]["id"] = vid
    assert validate(obj, SRC).vehicles[1].id == vid


@pytest.mark.parametrize(
    ("step", "rule"),
    [
        (0.0005, "must be at least 0.001 s"),
        (1e-9, "must be at least 0.001 s"),
        (0.0015, "must be a whole number of milliseconds"),
        (0.12345, "must be a whole number of milliseconds"),
        (50.0, "must not exceed the horizon (40 s)"),
    ],
)
def test_step_sumo_cannot_run(step: float, rule: str) -> None:
    refused(doc(params={"step": step}), "params.step", rule)


@pytest.mark.parametrize("step", [0.001, 0.05, 0.1, 0.3, 1, 40.0])
def test_step_in_whole_milliseconds_is_fine(step: float) -> None:
    assert validate(doc(params={"step": step}), SRC).params["step"] == step


def test_horizon_shorter_than_the_default_step() -> None:
    refused(doc(horizon=0.05), "horizon", "must be at least one step (0.1 s)")


@pytest.mark.parametrize("digits", [309, 4301, 20000])
def test_integers_with_thousands_of_digits(digits: int) -> None:
    text = json.dumps(doc()).replace('"v": 22.0', f'"v": {"9" * digits}')
    refused(text, 'vehicles[1] (id "o1").v', f"must be a finite number, not an integer of {digits} digits")
    text = json.dumps(doc()).replace('"x": -120.0', f'"x": -{"1" * digits}')
    refused(text, 'vehicles[1] (id "o1").x', f"not an integer of {digits} digits")


def test_long_integer_that_a_float_holds_is_read_as_a_number() -> None:
    text = json.dumps(doc(horizon=1)).replace('"horizon": 1', f'"horizon": 1{"0" * 299}')  # 300 digits
    refused(text, "horizon", "must be > 0 and <= 3600 s, not 1e+299")
    text = json.dumps(doc(horizon=1)).replace('"horizon": 1', f'"horizon": {"0" * 300}1')
    refused(text, "<json>", "line 1")  # leading zeros are not JSON


def test_huge_float_literal() -> None:
    text = json.dumps(doc()).replace('"v": 22.0', '"v": 1' + "0" * 400 + ".5")
    refused(text, 'vehicles[1] (id "o1").v', "must be a finite number, not inf")


@pytest.mark.parametrize(("where", "escape"), [("name", "\\ud800"), ("description", "a\\udfffb"),
                                               ("vehicles[0].id", "\\udc80")])
def test_lone_surrogates(where: str, escape: str) -> None:
    obj = doc(description="x")
    text = json.dumps(obj)
    if where == "vehicles[0].id":
        text = text.replace('"id": "R"', f'"id": "R{escape}"')
    else:
        text = text.replace(f'"{where}": "{obj[where]}"', f'"{where}": "{escape}"')
    refused(text, where, "must be valid Unicode text, not a lone surrogate")


def test_surrogate_pair_escape_is_valid_text() -> None:
    text = json.dumps(doc()).replace('"name": "awkward"', '"name": "\\ud83d\\ude97"')
    assert loads(text, SRC).name == "\U0001f697"


@pytest.mark.parametrize("value", [5e-324, -5e-324, 1e-310])
def test_subnormal_numbers(value: float) -> None:
    obj = doc()
    obj["vehicles"][1]["v"] = abs(value)
    refused(obj, 'vehicles[1] (id "o1").v', "SUMO refuses subnormal numbers")
    obj = doc()
    obj["vehicles"][0]["x"] = value
    refused(obj, 'vehicles[0] (id "R").x', "SUMO refuses subnormal numbers")


def test_smallest_normal_and_zero_speeds_are_fine() -> None:
    obj = doc()
    obj["vehicles"][1]["v"] = 2.2250738585072014e-308
    obj["vehicles"][0]["v"] = 0.0
    assert validate(obj, SRC).vehicles[1].v == 2.2250738585072014e-308
