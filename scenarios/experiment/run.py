"""One run of the experiment: ``RunSpec``, SUMO's options, ``run`` and the per-step loop.

Besides the per-step measurements (``measure``) a run reports ``total_delay`` (section
delay + insertion delay, unserved demand: ``totals``), ``hard_braking`` (braking beyond
Table 1 decel by controlled vehicles — every ramp vehicle and every vehicle that was ever
under a plan — and by the others) and, with ``RunSpec.ssm``, ``ssm_conflicts`` (SUMO's ssm
device on every vehicle, TTC < 1.5 s: ``ssm``).
"""

from __future__ import annotations

import shutil
import tempfile
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from mergeproof.scenarios.experiment.driver import Preemptive
from mergeproof.scenarios.experiment.measure import (
    TRACE_EVERY,
    TRACE_SPAN,
    X_OUT,
    Meas,
    free_flow_time,
    hard_braking,
    measure,
    origin_of,
    section,
    section_delays,
    summary,
    tripinfo,
)
from mergeproof.scenarios.experiment.observe import VARIABLES
from mergeproof.scenarios.experiment.ssm import conflicts, ssm_options
from mergeproof.scenarios.experiment.totals import Outcome, total_delay
from mergeproof.scenarios.network import Geometry, build_network, geometry
from mergeproof.scenarios.replay import sumo_options
from mergeproof.scenarios.traffic import Demand, demand_xml, departures
from mergeproof.strategies.params import DEFAULT, Params
from mergeproof.strategies.plan import LANES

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
    ssm: bool = False  # equip every vehicle with SUMO's ssm device (``ssm_conflicts``)


@dataclass
class RunEnd:
    """What the step loop hands to ``run`` besides the summary."""

    meas: Meas
    controlled: set[str]  # ramp vehicles and every vehicle ever under a plan
    pending: frozenset[str]  # vehicles never inserted when the run stopped
    t_stop: float  # s simulated


def options(spec: RunSpec, net: Path, routes: Path, trip: Path, P: Params,
            ssm_file: Path | None = None) -> list[str]:
    opts = sumo_options(net, routes, P)
    opts[opts.index("--seed") + 1] = str(spec.seed)
    end = spec.warmup + spec.duration + DRAIN
    extra = ssm_options(ssm_file) if spec.ssm and ssm_file is not None else []
    return [*opts, "--end", repr(end), "--tripinfo-output", str(trip),
            "--tripinfo-output.write-unfinished", "true", *extra]


def under_plan(ctl: Any) -> set[str]:
    """The vehicles ``ctl`` (the ``preemptive`` driver) controls now, read only: its
    ``owner`` and ``tracks`` maps (vehicle -> plan / per-step samples) and the vehicles
    braking under the shield after a plan (``braking``)."""
    out: set[str] = set()
    for name in ("owner", "tracks", "braking"):
        out.update(getattr(ctl, name, ()))
    return out


def run(spec: RunSpec, P: Params = DEFAULT, controller: str = "reference") -> dict[str, Any]:
    """Simulate ``spec`` in this process's libsumo and return its measurements;
    ``preemptive`` plans with ``controller`` (``strategies.controllers.resolve``)."""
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
        routes, trip, ssm = tmp / "demand.rou.xml", tmp / "tripinfo.xml", tmp / "ssm.xml"
        routes.write_text(demand_xml(demand, P, geo), encoding="utf-8")
        opts = options(spec, net, routes, trip, P, ssm)
        if libsumo.isLoaded():
            libsumo.load(opts)
        else:
            libsumo.start(["sumo", *opts])
        out, end = simulate(spec, P, geo, deps, vtypes, controller)
        libsumo.load(["-n", str(net), "--no-step-log", "true", "--end", "0"])  # flush the outputs
        depart_delay: dict[str, float] = {}
        out["tripinfo"] = tripinfo(trip, spec.warmup, P, depart_delay)
        scheduled = {d.id: d.depart for d in deps if d.depart >= spec.warmup - 1e-9}
        t_min = {o: free_flow_time(section(o, P)[1]) for o in ("main", "ramp")}
        outcome = Outcome(scheduled, section_delays(end.meas, P), depart_delay, end.pending, end.t_stop,
                          end.meas.t_in, t_min)
        out["total_delay"] = total_delay(outcome, origin_of)
        out["hard_braking"] = hard_braking(end.meas, end.controlled)
        out["controlled_vehicles"] = len(end.controlled)
        if spec.ssm:
            out["ssm_conflicts"] = conflicts(ssm, spec.warmup, spec.warmup + spec.duration, end.controlled)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    out["wall_s"] = round(time.perf_counter() - wall0, 2)
    return out


def simulate(
    spec: RunSpec, P: Params, geo: Geometry, deps: list[Any], vtypes: dict[str, str],
    controller: str = "reference",
) -> tuple[dict[str, Any], RunEnd]:
    import libsumo

    veh_api, sim = libsumo.vehicle, libsumo.simulation
    dt = float(P.step)
    lane_map = {lid: (LANES.index(lane), off) for lid, (lane, off) in geo.lane_offsets().items()}
    measured = {d.id for d in deps if d.depart >= spec.warmup - 1e-9}
    m = Meas(
        warmup=spec.warmup, end=spec.warmup + spec.duration, dt=dt,
        decel_dv={d.id: (float(P.types[d.vtype].decel) + 1e-6) * dt for d in deps},
        x_in={d.id: section(d.origin, P)[0] for d in deps}, measured=measured, P=P, vtypes=vtypes,
    )
    ctl = Preemptive(P, geo, vtypes, lane_map, controller) if spec.strategy == "preemptive" else None
    controlled = {d.id for d in deps if origin_of(d.id) == "ramp"}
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
            controlled |= under_plan(ctl)
        if k >= k_end and k % 10 == 0 and not any(s[3] and s[0] < X_OUT for s in m.veh.values()) \
                and not sim.getPendingVehicles():
            break  # the drain is over: every measured vehicle has left the measured section
    pending_ids = frozenset(sim.getPendingVehicles())
    pending = len(pending_ids)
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
    return out, RunEnd(m, controlled, pending_ids, round(k * dt, 1))
