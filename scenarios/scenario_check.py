"""The checks a scenario document is validated with (SPEC §4): each failure raises one
``InputError`` naming the source file, the place in the document and the rule."""

from __future__ import annotations

import json
import math
import numbers
from collections.abc import Callable
from typing import Any

from mergeproof.scenarios.errors import InputError


class NonFinite:
    """Stands in for a ``NaN``/``Infinity`` JSON literal so the field it sits in can be named."""

    def __init__(self, literal: str) -> None:
        self.literal = literal

    def __repr__(self) -> str:
        return self.literal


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
        return value

    def number(self, value: object, where: str) -> float:
        # bool is an int subclass in Python, but true is not a number in a scenario.
        if isinstance(value, NonFinite):
            raise self.fail(where, f"must be a finite number, not {value.literal}")
        if isinstance(value, bool) or not isinstance(value, numbers.Real):
            raise self.fail(where, f"must be a number, not {type_name(value)}")
        try:
            out = float(value)
        except OverflowError:
            out = math.inf
        if not math.isfinite(out):
            raise self.fail(where, f"must be a finite number, not {value!r}")
        return out

    def choice(self, value: object, options: tuple[str, ...], where: str) -> str:
        if not isinstance(value, str) or value not in options:
            shown = json.dumps(value) if isinstance(value, str) else type_name(value)
            raise self.fail(where, f"must be one of {', '.join(options)}, not {shown}")
        return value
