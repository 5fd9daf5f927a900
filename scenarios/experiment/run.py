"""One run of the experiment: ``RunSpec``, SUMO's options, ``run`` and the per-step loop."""

from __future__ import annotations

import shutil
import tempfile
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from scenarios.experiment.driver import Preemptive
from scenarios.experiment.measure import (
    TRACE_EVERY,
    TRACE_SPAN,
    X_OUT,
    Meas,
    measure,
    section,
    summary,
    tripinfo,
)
from scenarios.experiment.observe import VARIABLES
from scenarios.network import Geometry, build_network, geometry
from scenarios.replay import sumo_options
from scenarios.traffic import Demand, demand_xml, departures
from strategies.params import DEFAULT, Params
from strategies.plan import LANES

STRATEGIES = ("none", "preemptive")
DRAIN = 120.0  # s at most simulated after the last departure so measured vehicles finish
# Keys of a run's summary that measure this machine, not the run (left out of byte comparisons).
TIMING_KEYS = ("wall_s", "step_time_s", "control_time_s", "domain_time_s")


@dataclass(frozen=True)
class RunSpec:
    mainline: int
    ramp: int
    strategy: str
    seed: int
    warmup: float
    duration: float
    truck_share: float = 0.2
    trace: bool = False  # record outer-lane and ramp trajectories (figures)


def options(spec: RunSpec, net: Path, routes: Path, trip: Path, P: Params) -> list[str]:
    opts = sumo_options(net, routes, P)
    opts[opts.index("--seed") + 1] = str(spec.seed)
    end = spec.warmup + spec.duration + DRAIN
    return [*opts, "--end", repr(end), "--tripinfo-output", str(trip),
            "--tripinfo-output.write-unfinished", "true"]


def run(spec: RunSpec, P: Params = DEFAULT) -> dict[str, Any]:
    """Simulate ``spec`` in this process's libsumo and return its measurements."""
    import libsumo

    if spec.strategy not in STRATEGIES:
        raise ValueError(f"unknown strategy {spec.strategy!r}")
    wall0 = time.perf_counter()
    geo = geometry(P)
    net = build_network(P)
    demand = Demand(spec.mainline, spec.ramp, spec.warmup + spec.duration, spec.seed, spec.truck_share)
    deps = departures(demand)
    vtypes = {d.id: d.vtype for d in deps}
    tmp = Path(tempfile.mkdtemp(prefix="mergeproof-exp-"))
    try:
        routes, trip = tmp / "demand.rou.xml", tmp / "tripinfo.xml"
        routes.write_text(demand_xml(demand, P, geo), encoding="utf-8")
        opts = options(spec, net, routes, trip, P)
        if libsumo.isLoaded():
            libsumo.load(opts)
        else:
            libsumo.start(["sumo", *opts])
        out = simulate(spec, P, geo, deps, vtypes)
        libsumo.load(["-n", str(net), "--no-step-log", "true", "--end", "0"])  # flush tripinfo
        out["tripinfo"] = tripinfo(trip, spec.warmup, P)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    out["wall_s"] = round(time.perf_counter() - wall0, 2)
    return out


def simulate(
    spec: RunSpec, P: Params, geo: Geometry, deps: list[Any], vtypes: dict[str, str]
) -> dict[str, Any]:
    import libsumo

    veh_api, sim = libsumo.vehicle, libsumo.simulation
    dt = float(P.step)
    lane_map = {lid: (LANES.index(lane), off) for lid, (lane, off) in geo.lane_offsets().items()}
    measured = {d.id for d in deps if d.depart >= spec.warmup - 1e-9}
    m = Meas(
        warmup=spec.warmup, end=spec.warmup + spec.duration, dt=dt,
        decel_dv={d.id: (float(P.types[d.vtype].decel) + 1e-6) * dt for d in deps},
        x_in={d.id: section(d.origin, P)[0] for d in deps}, measured=measured,
    )
    ctl = Preemptive(P, geo, vtypes, lane_map) if spec.strategy == "preemptive" else None
    collisions: list[dict[str, Any]] = []
    seen: set[frozenset[str]] = set()
    res: dict[str, dict[int, Any]] = {}
    n_steps = round((spec.warmup + spec.duration + DRAIN) / dt)
    k_warm, k_end = round(spec.warmup / dt), round((spec.warmup + spec.duration) / dt)
    k_trace = round((spec.warmup + TRACE_SPAN) / dt)
    sim_time = ctl_time = 0.0
    step, get_all, departed, arrived = (libsumo.simulationStep, veh_api.getAllSubscriptionResults,
                                        sim.getDepartedIDList, sim.getArrivedIDList)
    get_collisions, subscribe = sim.getCollisions, veh_api.subscribe
    for k in range(1, n_steps + 1):
        t = k * dt
        if ctl is not None:
            c0 = time.perf_counter()
            ctl.before_step(veh_api, k, res)
            ctl_time += time.perf_counter() - c0
        s0 = time.perf_counter()
        step()
        sim_time += time.perf_counter() - s0
        for vid in departed():
            subscribe(vid, VARIABLES)
            if ctl is not None:
                ctl.departed(veh_api, vid)
        for vid in arrived():
            m.veh.pop(vid, None)
        res = get_all()
        cols = get_collisions()
        if cols:
            for c in cols:
                key = frozenset((c.collider, c.victim))
                if key not in seen:
                    seen.add(key)
                    row = {"time": round(t, 1), "collider": c.collider, "victim": c.victim,
                           "lane": c.lane, "pos": round(c.pos, 2)}
                    if ctl is not None:
                        row.update(ctl.classify(c.collider, c.victim))
                    collisions.append(row)
        measure(m, t, res, lane_map, k_warm <= k < k_end,
                 spec.trace and k_warm <= k < k_trace and k % TRACE_EVERY == 0)
        if ctl is not None:
            c0 = time.perf_counter()
            ctl.after_step(veh_api, k, res)
            ctl_time += time.perf_counter() - c0
        if k >= k_end and k % 10 == 0 and not any(s[3] and s[0] < X_OUT for s in m.veh.values()) \
                and not sim.getPendingVehicles():
            break  # the drain is over: every measured vehicle has left the measured section
    pending = len(sim.getPendingVehicles())
    out: dict[str, Any] = {"spec": asdict(spec), "collisions": collisions, "pending_end": pending,
                           "expected": len(deps), "n_measured": len(measured)}
    out.update(summary(m, P))
    out["step_time_s"] = round(sim_time, 2)
    out["control_time_s"] = round(ctl_time, 2)
    if ctl is not None:
        out["control"] = ctl.stats.summary()
        out["domain_time_s"] = round(ctl.domain_time, 2)
    if spec.trace:
        out["trace"] = m.trace
    return out
