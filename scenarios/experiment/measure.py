"""Measurement of one run (§4.2; module docstring of ``scenarios.experiment``): the pure
metric functions of Eq (33)–(35), the per-step observations, the summary and tripinfo.

Warm-up excluded: only vehicles scheduled to depart at t ≥ warm-up are measured;
per-step quantities only in [warm-up, warm-up + duration).

Braking beyond Table 1: a one-step speed drop beyond the type's decel × step (``decel_dv``)
starts an event (``emergency_braking`` counts them all); the events are also kept per
vehicle so that ``hard_braking`` can split them into controlled and other vehicles.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mergeproof.scenarios.experiment.observe import FUEL, LaneMap
from mergeproof.scenarios.experiment.stops import HALT, Stops, observe
from mergeproof.scenarios.experiment.stops import summary as stops_summary
from mergeproof.scenarios.replay_sumo import LANE, POS, SPEED, Results
from mergeproof.strategies.params import DEFAULT, Params

MAIN_IN, RAMP_IN, X_OUT = -900.0, -350.0, 650.0  # measured section (front bumper)
SPEED_BIN = 30.0  # s, Fig. 13
TRACE_EVERY = 5  # steps between trajectory samples (Fig. 9–12)
TRACE_SPAN = 300.0  # s of trajectories recorded after warm-up


def free_flow_time(segments: list[tuple[float, float]]) -> float:
    """Eq (34) over a section of segments (length L_k, free speed v_k): Σ L_k / v_k."""
    return sum(length / v for length, v in segments)


def section(origin: str, P: Params = DEFAULT) -> tuple[float, list[tuple[float, float]]]:
    """x_in of the measured section and its (length, v_free) segments, for mainline or ramp."""
    vmax, vramp = float(P.v_max), float(P.v_ramp)
    if origin == "main":
        return MAIN_IN, [(X_OUT - MAIN_IN, vmax)]
    return RAMP_IN, [(0.0 - RAMP_IN, vramp), (X_OUT, vmax)]


def mean_delay(t_act: list[float], t_min: float) -> float:
    """Eq (33): (1/n) Σ (t_i^act − t_i^min); NaN for no vehicle."""
    return sum(t - t_min for t in t_act) / len(t_act) if t_act else math.nan


def mean_speed(speeds: list[float]) -> float:
    """Eq (35): (1/n) Σ v_i over the n observed vehicles; NaN for none."""
    return sum(speeds) / len(speeds) if speeds else math.nan


def crossing(t: float, dt: float, x_prev: float, x_now: float, x_line: float) -> float | None:
    """The instant the front bumper crossed ``x_line`` during the step ending at t (linear)."""
    if x_prev < x_line <= x_now:
        return t - dt + dt * (x_line - x_prev) / (x_now - x_prev)
    return None


@dataclass
class Meas:
    """Everything one run accumulates for its summary."""

    warmup: float
    end: float
    dt: float
    decel_dv: dict[str, float]
    x_in: dict[str, float]
    measured: set[str]
    t_in: dict[str, float] = field(default_factory=dict)
    t_out: dict[str, float] = field(default_factory=dict)
    veh: dict[str, list[Any]] = field(default_factory=dict)
    emergency: int = 0
    emergency_max: float = 0.0
    hard: dict[str, int] = field(default_factory=dict)  # braking events beyond decel, per vehicle
    hard_max: dict[str, float] = field(default_factory=dict)  # the largest such drop / dt, per vehicle
    v_sum: dict[str, float] = field(default_factory=lambda: {"main": 0.0, "ramp": 0.0})
    v_n: dict[str, int] = field(default_factory=lambda: {"main": 0, "ramp": 0})
    bins: dict[int, list[float]] = field(default_factory=dict)
    fuel_mg: float = 0.0
    through: int = 0
    trace: list[tuple[float, float, float, int, int]] = field(default_factory=list)
    P: Params = DEFAULT
    vtypes: dict[str, str] = field(default_factory=dict)  # for ``stops`` (its room checks)
    stops: Stops = field(default_factory=Stops)


def measure(m: Meas, t: float, res: Results, lane_map: LaneMap,
             in_window: bool, tracing: bool) -> None:
    """One step's observations.  Per vehicle ``m.veh`` holds [x_prev, v_prev, x_in, measured,
    origin ("main" / "ramp"), dv of a full-decel step, braking now]."""
    dt, veh = m.dt, m.veh
    b = int((t - m.warmup) // SPEED_BIN)
    v_sum, v_n, t_in, t_out = m.v_sum, m.v_n, m.t_in, m.t_out
    acc = m.bins.setdefault(b, [0.0, 0]) if in_window else None
    resting: list[tuple[str, float]] = []
    outer: list[tuple[float, float, str]] = []
    L_b = float(m.P.L_b)
    for vid, r in res.items():
        li, off = lane_map[r[LANE]]
        x, v = r[POS] + off, r[SPEED]
        s = veh.get(vid)
        if s is None:
            s = veh[vid] = [x, v, m.x_in[vid], vid in m.measured, "ramp" if vid[0] == "r" else "main",
                            m.decel_dv[vid], False]
            xp = vp = None
        else:
            xp, vp = s[0], s[1]
            s[0], s[1] = x, v
            if s[3]:
                x_in = s[2]
                if xp < x_in <= x:
                    t_in[vid] = t - dt + dt * (x_in - xp) / (x - xp)
                if xp < X_OUT <= x:
                    t_out[vid] = t - dt + dt * (X_OUT - xp) / (x - xp)
        if not in_window:
            continue
        if li == 1:
            outer.append((x, v, vid))
        elif li == 0 and v <= HALT and 0.0 <= x <= L_b and s[4] == "ramp":
            resting.append((vid, x))
        m.fuel_mg += r[FUEL] * dt
        if xp is not None:
            if xp < X_OUT <= x:
                m.through += 1
            drop = vp - v
            if drop > s[5]:
                if not s[6]:
                    m.emergency += 1
                    m.hard[vid] = m.hard.get(vid, 0) + 1
                s[6] = True
                if drop / dt > m.emergency_max:
                    m.emergency_max = drop / dt
                if drop / dt > m.hard_max.get(vid, 0.0):
                    m.hard_max[vid] = drop / dt
            else:
                s[6] = False
        if s[2] <= x <= X_OUT:
            o = s[4]
            v_sum[o] += v
            v_n[o] += 1
            if o == "main":
                acc[0] += v  # type: ignore[index]
                acc[1] += 1  # type: ignore[index]
        if tracing and li < 2:
            m.trace.append((round(t, 1), round(x, 1), round(v, 2), li, 1 if vid[0] == "r" else 0))
    if resting:
        observe(m.stops, m.P, m.vtypes, resting, outer)


def origin_of(vid: str) -> str:
    """``"ramp"`` for the ramp stream's ids (``r…``, ``scenarios.traffic``), else ``"main"``."""
    return "ramp" if vid[0] == "r" else "main"


def section_delays(m: Meas, P: Params) -> dict[str, float]:
    """Eq (33)–(34) per vehicle through the measured section: t_out − t_in − t_min."""
    t_min = {o: free_flow_time(section(o, P)[1]) for o in ("main", "ramp")}
    return {v: m.t_out[v] - m.t_in[v] - t_min[origin_of(v)] for v in m.t_out if v in m.t_in}


def hard_braking(m: Meas, controlled: set[str]) -> dict[str, Any]:
    """Braking events beyond Table 1 decel in the window, split into ``controlled``
    vehicles and the others: events, distinct vehicles, the largest deceleration (m/s²)."""
    out: dict[str, Any] = {}
    for name, keep in (("controlled", True), ("other", False)):
        vids = sorted(v for v in m.hard if (v in controlled) == keep)
        out[name] = sum(m.hard[v] for v in vids)
        out[f"{name}_vehicles"] = len(vids)
        out[f"{name}_max_decel"] = round(max((m.hard_max.get(v, 0.0) for v in vids), default=0.0), 2)
    return out


def summary(m: Meas, P: Params) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for origin in ("main", "ramp"):
        _, segs = section(origin, P)
        t_min = free_flow_time(segs)
        acts = [m.t_out[v] - m.t_in[v] for v in m.t_out
                if v in m.t_in and (v[0] == "r") == (origin == "ramp")]
        out[f"{origin}_delay"] = mean_delay(acts, t_min)
        out[f"{origin}_n"] = len(acts)
        out[f"{origin}_t_min"] = round(t_min, 3)
        out[f"{origin}_speed"] = m.v_sum[origin] / m.v_n[origin] if m.v_n[origin] else math.nan
    duration = m.end - m.warmup
    out["fuel_g"] = m.fuel_mg / 1000.0
    out["throughput_vph"] = m.through * 3600.0 / duration
    out["emergency_braking"] = m.emergency
    out["emergency_max_decel"] = round(m.emergency_max, 2)
    out["ramp_stops"] = stops_summary(m.stops, m.dt)
    out["speed_series"] = [[round(k * SPEED_BIN, 1), s / n] for k, (s, n) in sorted(m.bins.items())]
    return out


def tripinfo(path: Path, warmup: float, P: Params,
             depart_delay: dict[str, float] | None = None) -> dict[str, Any]:
    """timeLoss and the insertion backlog (departDelay) of the measured vehicles; every
    vehicle's departDelay (inserted vehicles only: write-unfinished) into ``depart_delay``."""
    acc: dict[str, dict[str, list[float]]] = {
        o: {"timeLoss": [], "departDelay": []} for o in ("main", "ramp")
    }
    if path.is_file():
        for el in ET.parse(path).getroot().iter("tripinfo"):
            delay = float(el.get("departDelay", 0.0))
            if depart_delay is not None:
                depart_delay[el.get("id", "")] = delay
            if float(el.get("depart", 0.0)) - delay < warmup - 1e-9:
                continue
            o = "ramp" if el.get("id", "")[0] == "r" else "main"
            acc[o]["timeLoss"].append(float(el.get("timeLoss", 0.0)))
            acc[o]["departDelay"].append(delay)
    out: dict[str, Any] = {}
    for o, d in acc.items():
        out[f"{o}_timeLoss"] = mean_delay(d["timeLoss"], 0.0)
        out[f"{o}_departDelay_mean"] = mean_delay(d["departDelay"], 0.0)
        out[f"{o}_departDelay_max"] = max(d["departDelay"], default=math.nan)
        out[f"{o}_finished"] = len(d["timeLoss"])
    return out
