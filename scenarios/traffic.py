"""Demand of the paper's experiment (§4.1): seeded random arrivals as explicit vehicles.

Arrivals are generated here, not by SUMO's ``<flow>``: the same seed gives the same
vehicles (ids, types, departure times) under every strategy, so ``none`` and
``preemptive`` are compared on common random numbers.

* Mainline: ``q_main`` veh/h on EACH of the two lanes.  Trucks (CAT) never use the
  inner lane (SPEC §3.3), so all mainline trucks depart on the outer lane: the outer
  stream has truck share ``2 f`` and the inner stream none, which makes the mainline
  truck share ``f`` overall (``f`` ≤ 0.5).
* Ramp: ``q_ramp`` veh/h with truck share ``f``, from ``RAMP_START`` = 60 s on (when the
  mainline has filled the network; the warm-up is longer anyway).
* Headways per stream are shifted exponential, ``h_min + Exp(mean − h_min)`` with
  ``h_min = min(1.5 s, 0.6 · mean)``: Poisson-like arrivals without sub-second
  headways that no departure speed could insert.
* ``departSpeed="max"`` (the lane limit): at the default speed 0 a lane takes only
  ≈1200–1440 veh/h (SUMO-NOTES), so 1800 veh/h/lane would never be inserted.
  What SUMO could not insert on time shows as tripinfo ``departDelay`` and in
  ``simulation.getPendingVehicles()``; the experiment reports both.
"""

from __future__ import annotations

from dataclasses import dataclass
from types import SimpleNamespace

import numpy as np
from mergeproof.scenarios.network import Geometry
from mergeproof.scenarios.replay import routes_xml
from mergeproof.strategies.params import Params

MAINLINE_FLOWS = (1000, 1400, 1800)  # veh/h/lane
RAMP_FLOWS = (300, 500, 600)  # veh/h
TRUCK_SHARE = 0.2
MAIN_ROUTE = ("main_in", "merge", "main_out")
RAMP_ROUTE = ("ramp", "merge", "main_out")
# The mainline needs ≈ 40 s to fill the 1.7 km network; a ramp vehicle arriving before
# that meets an empty outer lane (for which ``reference`` has no candidate p at all).
RAMP_START = 60.0


@dataclass(frozen=True)
class Demand:
    """One experiment's traffic: flows, truck share, the horizon and the seed."""

    mainline: int  # veh/h per mainline lane
    ramp: int  # veh/h
    end: float  # s: no departures at or after this time
    seed: int
    truck_share: float = TRUCK_SHARE
    ramp_start: float = RAMP_START  # s: ramp departures begin once the mainline has filled


@dataclass(frozen=True)
class Departure:
    id: str
    vtype: str  # "CAV" | "CAT"
    origin: str  # "main" | "ramp"
    lane: int  # SUMO departLane on the first edge
    depart: float


def headways(rng: np.random.Generator, rate_per_h: float, end: float, start: float = 0.0) -> list[float]:
    """Arrival times in [start, end) of a stream of ``rate_per_h`` veh/h (shifted exponential)."""
    if rate_per_h <= 0:
        return []
    mean = 3600.0 / rate_per_h
    h_min = min(1.5, 0.6 * mean)
    out: list[float] = []
    t = start + float(rng.uniform(0.0, mean))
    while t < end:
        out.append(round(t, 1))  # on the 0.1 s step grid
        t += h_min + float(rng.exponential(mean - h_min))
    return out


def departures(d: Demand) -> list[Departure]:
    """Every vehicle of ``d``, sorted by departure time (ties by id)."""
    if not 0.0 <= d.truck_share <= 0.5:
        raise ValueError("truck share must lie in [0, 0.5]: mainline trucks all use the outer lane")
    rng = np.random.default_rng(d.seed)
    streams = (
        ("o", "main", 0, d.mainline, 2 * d.truck_share, 0.0),
        ("i", "main", 1, d.mainline, 0.0, 0.0),
        ("r", "ramp", 0, d.ramp, d.truck_share, d.ramp_start),
    )
    out: list[Departure] = []
    for prefix, origin, lane, rate, share, start in streams:
        for k, t in enumerate(headways(rng, rate, d.end, start)):
            vtype = "CAT" if rng.random() < share else "CAV"
            out.append(Departure(f"{prefix}{k}", vtype, origin, lane, t))
    out.sort(key=lambda dep: (dep.depart, dep.id))
    return out


def demand_xml(d: Demand, P: Params, geo: Geometry) -> str:
    """The routes file: the Table 1 vTypes of the replay and one ``<vehicle>`` per departure."""
    head = routes_xml(SimpleNamespace(vehicles=()), P, geo)  # type: ignore[arg-type]
    lines = [
        '    <route id="main" edges="{}"/>'.format(" ".join(MAIN_ROUTE)),
        '    <route id="ramp" edges="{}"/>'.format(" ".join(RAMP_ROUTE)),
    ]
    for dep in departures(d):
        lines.append(
            f'    <vehicle id="{dep.id}" type="{dep.vtype}" route="{dep.origin}" depart="{dep.depart:.1f}" '
            f'departLane="{dep.lane}" departPos="base" departSpeed="max"/>'
        )
    return head.replace("</routes>", "\n".join(lines) + "\n</routes>")


__all__ = ["MAINLINE_FLOWS", "RAMP_FLOWS", "TRUCK_SHARE", "Demand", "Departure", "demand_xml", "departures"]
