"""The checks a scenario document is validated with (SPEC §4): each failure raises one
``InputError`` naming the source file, the place in the document and the rule."""

from __future__ import annotations

import json
import math
import numbers
import sys
from collections.abc import Callable
from typing import Any

from mergeproof.scenarios.errors import InputError


class NonFinite:
    """Stands in for a ``NaN``/``Infinity`` JSON literal so the field it sits in can be named."""

    def __init__(self, literal: str) -> None:
        self.literal = literal

    def __repr__(self) -> str:
        return self.literal


class LongInt:
    """Stands in for an integer literal too long to be a finite float (json would raise for
    over 4300 digits, and ``float()`` overflows past 308), so the field can be named."""

    def __init__(self, text: str) -> None:
        self.digits = len(text.lstrip("-"))

    def __repr__(self) -> str:
        return f"an integer of {self.digits} digits"


#: Every integer of at most this many digits is below 1e308, a finite float.
FLOAT_DIGITS = 308
#: Characters SUMO 1.28 refuses in a vehicle id ("Invalid vehicle id ... Contains invalid
#: characters", checked one by one through libsumo), besides non-printable ones.
SUMO_ID_FORBIDDEN = " \t\n\r|\\'\";,<>&"


def parse_int(text: str) -> int | LongInt:
    """``json.loads``'s ``parse_int``: the integer, or a ``LongInt`` for one no float can hold."""
    return int(text) if len(text.lstrip("-")) <= FLOAT_DIGITS else LongInt(text)


def no_duplicate_keys(source: str) -> Callable[[list[tuple[str, Any]]], dict[str, Any]]:
    """A ``json.loads`` object hook that rejects a key given twice in one object."""

    def hook(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
        out: dict[str, Any] = {}
        for key, value in pairs:
            if key in out:
                raise InputError(source, "<json>", f"duplicate key {json.dumps(key)}")
            out[key] = value
        return out

    return hook


def type_name(value: object) -> str:
    """How a JSON value's type is named in a message ("a string", "null", "NaN", ...)."""
    if isinstance(value, NonFinite):
        return value.literal
    if isinstance(value, LongInt):
        return "a number"
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "a boolean"
    if isinstance(value, str):
        return "a string"
    if isinstance(value, numbers.Real):
        return "a number"
    if isinstance(value, list | tuple):
        return "a list"
    if isinstance(value, dict):
        return "an object"
    return type(value).__name__


def quote(value: object) -> str:
    """A value as shown in a message: strings as JSON, anything else by ``repr``."""
    return json.dumps(value) if isinstance(value, str) else repr(value)


def fmt(x: float) -> str:
    """A number as shown in a message."""
    return f"{x:.6g}"


class Checker:
    """Validation state for one document: the source name for every error it raises."""

    def __init__(self, source: str) -> None:
        self.source = source

    def fail(self, where: str, rule: str) -> InputError:
        return InputError(self.source, where, rule)

    def keys(self, obj: dict[str, Any], allowed: tuple[str, ...], where: str) -> None:
        for key in obj:
            if key not in allowed:
                name = key if isinstance(key, str) and key.isidentifier() else quote(key)
                raise self.fail(f"{where}{name}", f"unknown key (allowed: {', '.join(allowed)})")

    def string(self, value: object, where: str, *, empty_ok: bool = False) -> str:
        if not isinstance(value, str):
            raise self.fail(where, f"must be a string, not {type_name(value)}")
        if not empty_ok and not value:
            raise self.fail(where, "must be a non-empty string")
        # JSON's \udxxx escapes can spell a lone surrogate: no valid text, no UTF-8 file, no XML.
        bad = next((i for i, c in enumerate(value) if 0xD800 <= ord(c) <= 0xDFFF), None)
        if bad is not None:
            raise self.fail(where, f"must be valid Unicode text, not a lone surrogate "
                                   f"(\\u{ord(value[bad]):04x} at character {bad})")
        return value

    def vehicle_id(self, value: object, where: str) -> str:
        """A string SUMO accepts as a vehicle id (else SUMO refuses the whole scenario)."""
        vid = self.string(value, where)
        bad = sorted({c for c in vid if c in SUMO_ID_FORBIDDEN or not c.isprintable()})
        if bad:
            shown = " ".join(json.dumps(c) for c in bad)
            raise self.fail(where, f"contains {shown}, which SUMO does not accept in a vehicle id "
                                   f"(no spaces, control characters or any of {SUMO_ID_FORBIDDEN.strip()})")
        return vid

    def number(self, value: object, where: str) -> float:
        # bool is an int subclass in Python, but true is not a number in a scenario.
        if isinstance(value, NonFinite):
            raise self.fail(where, f"must be a finite number, not {value.literal}")
        if isinstance(value, LongInt):
            raise self.fail(where, f"must be a finite number, not {value!r}")
        if isinstance(value, bool) or not isinstance(value, numbers.Real):
            raise self.fail(where, f"must be a number, not {type_name(value)}")
        try:
            out = float(value)
        except OverflowError:
            out = math.inf
        if not math.isfinite(out):
            raise self.fail(where, f"must be a finite number, not {value!r}")
        if out != 0 and abs(out) < sys.float_info.min:
            # SUMO cannot read a subnormal number back ("Invalid departSpeed definition '5e-324'").
            raise self.fail(where, f"must be 0 or at least {sys.float_info.min!r} in magnitude "
                                   f"(SUMO refuses subnormal numbers), not {value!r}")
        return out

    def choice(self, value: object, options: tuple[str, ...], where: str) -> str:
        if not isinstance(value, str) or value not in options:
            shown = json.dumps(value) if isinstance(value, str) else type_name(value)
            raise self.fail(where, f"must be one of {', '.join(options)}, not {shown}")
        return value
