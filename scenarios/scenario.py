"""Scenario files, SPEC §4 (``mergeproof.scenario/1``): validation, loading, saving.

A file that breaks a rule raises ``InputError(file, field, rule)`` before anything is
simulated; the field names the vehicle by index and id so the user can find it.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from decimal import Decimal
from pathlib import Path
from typing import Any

from mergeproof.scenarios.atomic import write_atomic
from mergeproof.scenarios.errors import InputError
from mergeproof.scenarios.files import read_text
from mergeproof.scenarios.scenario_actions import Action, parse_actions
from mergeproof.scenarios.scenario_check import (
    Checker,
    NonFinite,
    fmt,
    no_duplicate_keys,
    parse_int,
    type_name,
)
from mergeproof.strategies.interface import IMPORT_PATH
from mergeproof.strategies.params import DEFAULT, OVERRIDABLE, TYPES, Params

FORMAT = "mergeproof.scenario/1"
LANES = ("ramp", "outer", "inner")
CONTROLLERS = ("paper", "reference", "none")
VERDICTS = ("safe", "gap_violation", "collision", "no_merge", "diverged")
DEFAULT_HORIZON = 40.0
MAX_HORIZON = 3600.0
MIN_STEP = 0.001  # s: SUMO counts time in whole milliseconds

# SPEC §4 key order; dumps() writes keys in exactly this order.
TOP_KEYS = ("format", "name", "description", "horizon", "target", "params", "vehicles", "expect")
VEHICLE_KEYS = ("id", "type", "lane", "x", "v")  # required, in this order
OPTIONAL_VEHICLE_KEYS = ("actions",)


@dataclass(frozen=True)
class ScenarioVehicle:
    """One vehicle at t = 0; ``x`` is the front bumper (SPEC §1), ``v`` in m/s;
    ``actions`` its script (SPEC §4), empty for a vehicle that drives on its own."""

    id: str
    type: str
    lane: str
    x: float
    v: float
    actions: tuple[Action, ...] = ()


@dataclass(frozen=True)
class Scenario:
    """A validated scenario. ``source`` is where it came from and takes no part in equality."""

    name: str
    description: str
    horizon: float
    target: str
    params: dict[str, float]
    vehicles: tuple[ScenarioVehicle, ...]
    expect: dict[str, str]
    source: str = field(default="<memory>", compare=False)

    def world(self) -> Params:
        """SPEC §1 parameters with this scenario's ``params`` overrides applied."""
        return DEFAULT.with_overrides(self.params)

    @property
    def scripted(self) -> frozenset[str]:
        """Ids of the vehicles with ``actions``: outside every plan."""
        return frozenset(veh.id for veh in self.vehicles if veh.actions)

    def vehicle(self, id: str) -> ScenarioVehicle:
        """The vehicle with this id; ``KeyError`` if there is none."""
        for veh in self.vehicles:
            if veh.id == id:
                return veh
        raise KeyError(id)


def validate(obj: object, source: str) -> Scenario:
    """Check a parsed scenario document against SPEC §4 and return it as a ``Scenario``."""
    chk = Checker(source)
    if not isinstance(obj, dict):
        raise chk.fail("<root>", f"must be a JSON object, not {type_name(obj)}")
    chk.keys(obj, TOP_KEYS, "")
    if "format" not in obj:
        raise chk.fail("format", f'missing required field (must be "{FORMAT}")')
    if obj["format"] != FORMAT:
        shown = json.dumps(obj["format"]) if isinstance(obj["format"], str) else type_name(obj["format"])
        raise chk.fail("format", f'must be "{FORMAT}", not {shown}')
    if "name" not in obj:
        raise chk.fail("name", "missing required field")
    name = chk.string(obj["name"], "name")
    description = chk.string(obj.get("description", ""), "description", empty_ok=True)

    horizon = DEFAULT_HORIZON
    if "horizon" in obj:
        horizon = chk.number(obj["horizon"], "horizon")
        if not 0 < horizon <= MAX_HORIZON:
            raise chk.fail("horizon", f"must be > 0 and <= {fmt(MAX_HORIZON)} s, not {fmt(horizon)}")

    params = _params(chk, obj.get("params", {}))
    _step(chk, params, horizon)
    world = DEFAULT.with_overrides(params)
    if "vehicles" not in obj:
        raise chk.fail("vehicles", "missing required field")
    vehicles = _vehicles(chk, obj["vehicles"], world, horizon)
    target = _target(chk, obj, vehicles)
    for i, veh in enumerate(vehicles):
        if veh.id == target and veh.actions:
            raise chk.fail(
                f"vehicles[{i}] (id {json.dumps(veh.id)}).actions",
                "the target ramp vehicle (the one the controller plans for) may not be scripted",
            )
    expect = _expect(chk, obj.get("expect", {}))
    return Scenario(name, description, horizon, target, params, vehicles, expect, source)


def _params(chk: Checker, raw: object) -> dict[str, float]:
    if not isinstance(raw, dict):
        raise chk.fail("params", f"must be an object, not {type_name(raw)}")
    chk.keys(raw, OVERRIDABLE, "params.")
    out: dict[str, float] = {}
    for key, value in raw.items():
        num = chk.number(value, f"params.{key}")
        if num <= 0:
            raise chk.fail(f"params.{key}", f"must be a positive number, not {fmt(num)}")
        out[key] = num
    world = DEFAULT.with_overrides(out)
    # Overrides that contradict each other describe no network the controller can run on.
    if world.v_min > world.v_max:
        raise chk.fail("params.v_min", f"must not exceed v_max ({fmt(float(world.v_max))} m/s)")
    if world.v_ramp > world.v_max:
        raise chk.fail("params.v_ramp", f"must not exceed v_max ({fmt(float(world.v_max))} m/s)")
    if world.L_b > world.main_end:
        raise chk.fail("params.L_b", f"must not exceed the mainline end x = {fmt(float(world.main_end))}")
    return out


def _step(chk: Checker, params: dict[str, float], horizon: float) -> None:
    """SUMO's step is a whole number of milliseconds, at least one; a run of the horizon
    must hold at least one step."""
    if "step" not in params:
        if horizon < float(DEFAULT.step):
            raise chk.fail("horizon", f"must be at least one step ({fmt(float(DEFAULT.step))} s), "
                                      f"not {fmt(horizon)}")
        return
    step = params["step"]
    if step < MIN_STEP:
        raise chk.fail("params.step", f"must be at least {fmt(MIN_STEP)} s (SUMO's smallest step, 1 ms), "
                                      f"not {step!r}")
    # repr is the shortest decimal that reads back as this float: what the user wrote.
    if (Decimal(repr(step)) * 1000) % 1:
        raise chk.fail("params.step", f"must be a whole number of milliseconds (SUMO's step is in ms), "
                                      f"not {step!r} s")
    if step > horizon:
        raise chk.fail("params.step", f"must not exceed the horizon ({fmt(horizon)} s), not {fmt(step)} s")


def _lane_extent(world: Params, lane: str) -> tuple[float, float]:
    if lane == "ramp":
        return float(world.ramp_start), float(world.L_b)
    return float(world.main_start), float(world.main_end)


def _vehicles(chk: Checker, raw: object, world: Params, horizon: float) -> tuple[ScenarioVehicle, ...]:
    if not isinstance(raw, list):
        raise chk.fail("vehicles", f"must be a list, not {type_name(raw)}")
    if not raw:
        raise chk.fail("vehicles", "must hold at least one vehicle")
    v_max = float(world.v_max)
    seen: dict[str, int] = {}
    out: list[ScenarioVehicle] = []
    for i, item in enumerate(raw):
        here = f"vehicles[{i}]"
        if not isinstance(item, dict):
            raise chk.fail(here, f"must be an object, not {type_name(item)}")
        if "id" not in item:
            raise chk.fail(f"{here}.id", "missing required field")
        vid = chk.vehicle_id(item["id"], f"{here}.id")
        here = f"{here} (id {json.dumps(vid)})"
        if vid in seen:
            raise chk.fail(f"{here}.id", f"duplicate id (also vehicles[{seen[vid]}])")
        seen[vid] = i
        chk.keys(item, VEHICLE_KEYS + OPTIONAL_VEHICLE_KEYS, f"{here}.")
        for key in VEHICLE_KEYS:
            if key not in item:
                raise chk.fail(f"{here}.{key}", "missing required field")
        vtype = chk.choice(item["type"], tuple(TYPES), f"{here}.type")
        lane = chk.choice(item["lane"], LANES, f"{here}.lane")
        if vtype == "CAT" and lane == "inner":
            raise chk.fail(f"{here}.lane", "a CAT may not use the inner lane (CAVs only, SPEC §3.3)")
        x = chk.number(item["x"], f"{here}.x")
        v = chk.number(item["v"], f"{here}.v")
        if not 0 <= v <= v_max:
            rule = f"must be in [0, v_max = {fmt(v_max)}] m/s, not {fmt(v)}"
            if v > v_max and v * 10 / 36 <= v_max:
                rule += f" (speeds are m/s; {fmt(v)} looks like km/h)"
            raise chk.fail(f"{here}.v", rule)
        start, end = _lane_extent(world, lane)
        length = float(TYPES[vtype].length)
        # x is the front bumper, so the whole body [x - L, x] must lie on the lane.
        if not (x - length >= start and x <= end):
            raise chk.fail(
                f"{here}.x",
                f"outside lane {lane}: the {vtype} body [x - {fmt(length)}, x] must lie in "
                f"[{fmt(start)}, {fmt(end)}], so x in [{fmt(start + length)}, {fmt(end)}], not {fmt(x)}",
            )
        actions: tuple[Action, ...] = ()
        if "actions" in item:
            actions = parse_actions(chk, item["actions"], here, vtype, lane, world, horizon)
        out.append(ScenarioVehicle(vid, vtype, lane, x, v, actions))
    _no_overlap(chk, out)
    return tuple(out)


def _no_overlap(chk: Checker, vehicles: list[ScenarioVehicle]) -> None:
    # Sorted by front bumper, any overlap implies one between neighbours, so checking
    # neighbours suffices. Touching bodies (gap exactly 0) are allowed.
    index = {veh.id: i for i, veh in enumerate(vehicles)}
    for lane in LANES:
        in_lane = sorted((veh for veh in vehicles if veh.lane == lane), key=lambda veh: veh.x)
        for follower, leader in zip(in_lane, in_lane[1:], strict=False):
            rear = leader.x - float(TYPES[leader.type].length)
            if rear < follower.x:
                i = index[follower.id]
                raise chk.fail(
                    f"vehicles[{i}] (id {json.dumps(follower.id)}).x",
                    f"overlaps vehicle {json.dumps(leader.id)} in lane {lane}: front bumper at "
                    f"{fmt(follower.x)} is past its rear bumper at {fmt(rear)}",
                )


def _target(chk: Checker, obj: dict[str, Any], vehicles: tuple[ScenarioVehicle, ...]) -> str:
    ramp = [veh for veh in vehicles if veh.lane == "ramp"]
    if "target" not in obj:
        if not ramp:
            raise chk.fail("target", "no ramp vehicle to default to (the target must be a ramp vehicle)")
        return max(ramp, key=lambda veh: veh.x).id
    target = chk.string(obj["target"], "target")
    lane = next((veh.lane for veh in vehicles if veh.id == target), None)
    if lane is None:
        raise chk.fail("target", f"names no vehicle ({json.dumps(target)} is not an id in vehicles)")
    if lane != "ramp":
        raise chk.fail("target", f"must name a ramp vehicle ({json.dumps(target)} is in lane {lane})")
    return target


def _expect(chk: Checker, raw: object) -> dict[str, str]:
    if not isinstance(raw, dict):
        raise chk.fail("expect", f"must be an object, not {type_name(raw)}")
    # A user's controller is keyed by its import path (``package.module:attr``), resolved
    # only when replayed: a corpus file stays readable where that module is not importable.
    chk.keys(raw, CONTROLLERS + tuple(k for k in raw if isinstance(k, str) and IMPORT_PATH.fullmatch(k)),
             "expect.")
    return {key: chk.choice(value, VERDICTS, f"expect.{key}") for key, value in raw.items()}


def loads(text: str, source: str = "<memory>") -> Scenario:
    """Parse and validate scenario JSON text; ``source`` names it in errors."""
    try:
        obj = json.loads(text, parse_constant=NonFinite, parse_int=parse_int,
                         object_pairs_hook=no_duplicate_keys(source))
    except json.JSONDecodeError as exc:
        raise InputError(source, "<json>", f"{exc.msg} (line {exc.lineno}, column {exc.colno})") from None
    except RecursionError:
        raise InputError(source, "<json>", "nested too deeply") from None
    except ValueError as exc:  # anything else json refuses to convert; one line, never a traceback
        raise InputError(source, "<json>", str(exc)) from None
    return validate(obj, source)


def load(path: str | Path) -> Scenario:
    """Read and validate one scenario file."""
    source = str(path)
    return loads(read_text(source), source)


def _line(obj: object) -> str:
    return json.dumps(obj, separators=(", ", ": "))


def _vehicle_json(veh: ScenarioVehicle) -> dict[str, Any]:
    out: dict[str, Any] = {"id": veh.id, "type": veh.type, "lane": veh.lane, "x": float(veh.x),
                           "v": float(veh.v)}
    if veh.actions:  # written only when there is a script: files without one keep their bytes
        out["actions"] = [a.to_json() for a in veh.actions]
    return out


def dumps(scn: Scenario) -> str:
    """Deterministic JSON text: SPEC §4 key order, 2-space indent, one vehicle per line.

    Every key is written, defaults included, so a saved file states the whole scenario.
    Floats go through ``repr`` (json's float format), so loads(dumps(s)) == s exactly.
    """
    head = {
        "format": FORMAT,
        "name": scn.name,
        "description": scn.description,
        "horizon": float(scn.horizon),
        "target": scn.target,
        "params": {k: float(v) for k, v in scn.params.items()},
    }
    lines = ["{"]
    lines += [f"  {json.dumps(k)}: {_line(v)}," for k, v in head.items()]
    lines.append('  "vehicles": [')
    rows = [_line(_vehicle_json(veh)) for veh in scn.vehicles]
    lines += [f"    {row}," for row in rows[:-1]] + [f"    {row}" for row in rows[-1:]]
    lines.append("  ],")
    lines.append(f'  "expect": {_line(dict(scn.expect))}')
    lines.append("}")
    return "\n".join(lines) + "\n"


def save(scn: Scenario, path: str | Path) -> None:
    """Write ``scn`` to ``path`` atomically."""
    write_atomic(path, dumps(scn))


__all__ = [
    "Action",
    "CONTROLLERS",
    "FORMAT",
    "LANES",
    "VERDICTS",
    "Scenario",
    "ScenarioVehicle",
    "dumps",
    "load",
    "loads",
    "save",
    "validate",
]
