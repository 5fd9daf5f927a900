"""Turn a concrete state found by z3 or Hypothesis into a SPEC §4 scenario."""

from __future__ import annotations

from fractions import Fraction

from strategies.params import DEFAULT, Params

from .core.domain import Shape

LANES = {"R": "ramp", "p": "outer", "pm1": "outer", "pp1": "outer", "q": "inner", "qp1": "inner"}


def shape_types(shape: Shape) -> dict[str, str | None]:
    return {"R": shape.R, "p": shape.p, "pm1": shape.pm1, "pp1": shape.pp1,
            "q": "CAV" if shape.q else None, "qp1": "CAV" if shape.qp1 else None}


def scenario(name: str, description: str, shape: Shape, values: dict[str, Fraction], horizon: float = 40.0,
             expect: dict[str, str] | None = None, P: Params = DEFAULT) -> dict:
    vehicles = []
    for vid, vtype in shape_types(shape).items():
        if vtype is None:
            continue
        vehicles.append({"id": vid, "type": vtype, "lane": LANES[vid],
                         "x": float(values[f"{vid}.x"]), "v": float(values[f"{vid}.v"])})
    vehicles.sort(key=lambda v: (v["lane"], -v["x"]))
    obj = {"format": "mergeproof.scenario/1", "name": name, "description": description,
           "horizon": horizon, "target": "R", "params": {}, "vehicles": vehicles}
    if expect:
        obj["expect"] = expect
    return obj


def size(values: dict[str, Fraction]) -> tuple[int, float]:
    """How small a counterexample is: fewer vehicles first, then smaller numbers."""
    return (len(values), float(sum(abs(v) for v in values.values())))
