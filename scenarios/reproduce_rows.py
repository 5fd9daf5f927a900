"""Aggregation of ``mergeproof reproduce`` (pure): the runs of each flow combination over
its K seeds become one row of ``table2.json``; the no-ramp floor and the truck-share
sensitivity rows likewise.

Per row and metric: each strategy's mean over seeds and Eq (36) in both readings
(``reproduce_stats.both_readings``).  Counts (collisions, braking events, conflicts,
merges, unserved vehicles) are summed over the seeds; means of means are over seeds.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

from mergeproof.scenarios.reproduce_stats import both_readings, ci95, mean, sum_counts

STRATS = ("none", "preemptive")
GAP_ACCEPT = "gap.accept"  # the case path of a proved gap-acceptance merge (SPEC §2)
METRICS = (  # (row key, run key, higher is better)
    ("mainline_delay", "main_delay", False),
    ("ramp_delay", "ramp_delay", False),
    ("mainline_speed", "main_speed", True),
    ("ramp_speed", "ramp_speed", True),
    ("fuel", "fuel_g", False),
    ("mainline_timeLoss", "main_timeLoss", False),
    ("ramp_timeLoss", "ramp_timeLoss", False),
    ("throughput", "throughput_vph", True),
)
SENSITIVITY_METRICS = ("mainline_delay", "ramp_delay", "throughput")
HARD_SUMS = ("controlled", "controlled_vehicles", "other", "other_vehicles")
SSM_SUMS = ("conflicts", "controlled", "other", "following", "merging")
STOP_SUMS = ("vehicles", "seconds", "with_gap_vehicles", "with_gap_seconds")  # ``experiment.stops``
TOTAL_SUMS = ("measured", "unfinished", "unserved")
TOTAL_MEANS = ("delay", "insertion_delay", "total", "unserved_wait", "total_with_unserved")

Key = tuple[int, int, str, int, float]  # (mainline, ramp, strategy, seed, truck share)


def get(res: dict[str, Any], key: str) -> float:
    v = res.get(key, res.get("tripinfo", {}).get(key))
    return float(v) if v is not None else math.nan


def rnd(x: float | None, nd: int = 3) -> float | None:
    return None if x is None or not math.isfinite(x) else round(x, nd)


def index(results: list[dict[str, Any]]) -> dict[Key, dict[str, Any]]:
    out: dict[Key, dict[str, Any]] = {}
    for res in results:
        s = res["spec"]
        out[(s["mainline"], s["ramp"], s["strategy"], s["seed"], float(s["truck_share"]))] = res
    return out


def metric(pairs: list[tuple[dict[str, Any], dict[str, Any]]], key: str, hib: bool) -> dict[str, Any]:
    """One metric of a row: each strategy's mean over seeds, Eq (36) both ways, and
    ``ci95`` (the per-seed t-interval, kept from the first format)."""
    nc = [get(a, key) for a, _ in pairs]
    pc = [get(b, key) for _, b in pairs]
    imp = both_readings(nc, pc, hib)
    return {"none": rnd(mean(nc)), "preemptive": rnd(mean(pc)), "improvement": imp,
            "ci95": imp["per_seed_ci95"]}


def total_delay(runs: list[dict[str, Any]]) -> dict[str, Any]:
    """``totals.total_delay`` over seeds: counts summed, means averaged over seeds."""
    out: dict[str, Any] = {}
    for o in ("main", "ramp"):
        parts = [r["total_delay"][o] for r in runs if "total_delay" in r]
        d: dict[str, Any] = {k: sum(p[k] for p in parts) for k in TOTAL_SUMS}
        d.update({k: rnd(mean([float(p[k]) for p in parts])) for k in TOTAL_MEANS})
        out[o] = d
    return out


def hard_braking(runs: list[dict[str, Any]]) -> dict[str, Any]:
    parts = [r["hard_braking"] for r in runs if "hard_braking" in r]
    d: dict[str, Any] = {k: sum(p[k] for p in parts) for k in HARD_SUMS}
    for k in ("controlled_max_decel", "other_max_decel"):
        d[k] = max((p[k] for p in parts), default=0.0)
    return d


def ramp_stops(runs: list[dict[str, Any]]) -> dict[str, Any]:
    """``experiment.stops`` over seeds: vehicles and seconds summed."""
    parts = [r["ramp_stops"] for r in runs if "ramp_stops" in r]
    return {k: rnd(sum(p[k] for p in parts)) if k.endswith("seconds") else sum(p[k] for p in parts)
            for k in STOP_SUMS}


def ssm(runs: list[dict[str, Any]]) -> dict[str, Any] | None:
    parts = [r["ssm_conflicts"] for r in runs if "ssm_conflicts" in r]
    if not parts:
        return None
    d: dict[str, Any] = {k: sum(p[k] for p in parts) for k in SSM_SUMS}
    ttc = [p["min_ttc"] for p in parts if p["min_ttc"] is not None]
    d["min_ttc"] = min(ttc, default=None)
    d["seeds"] = len(parts)
    return d


def merge_control(ctl: list[dict[str, Any]]) -> dict[str, Any]:
    """The ``control`` blocks of the seeds, whatever counters they carry: integers summed,
    floats (``max_divergence_m``) maxed, count maps merged (``shield`` in its own order,
    ``fail_reasons`` by count, the others by key)."""
    out: dict[str, Any] = {}
    for c in ctl:
        for k, v in c.items():
            if isinstance(v, bool) or isinstance(v, list):
                continue
            if isinstance(v, int):
                out[k] = out.get(k, 0) + v
            elif isinstance(v, float):
                out[k] = max(out.get(k, v), v)
            elif isinstance(v, dict):
                acc = out.setdefault(k, {})
                for kk, n in v.items():
                    acc[kk] = acc.get(kk, 0) + n
    for k, v in out.items():
        if not isinstance(v, dict) or k == "shield":
            continue
        if k == "fail_reasons":
            out[k] = sum_counts([v])
        else:
            out[k] = dict(sorted(v.items()))
    return out


def merges(ctl: list[dict[str, Any]]) -> dict[str, int]:
    """Merges by case path (``control.merged_paths``), summed over the seeds."""
    return dict(sorted(sum_counts(c.get("merged_paths", {}) for c in ctl).items()))


def split_merges(paths: dict[str, int]) -> dict[str, int]:
    """Proved gap acceptance (path ``gap.accept``) against proved cooperative (any other)."""
    gap = sum(n for p, n in paths.items() if p.split("/")[0] == GAP_ACCEPT)
    return {"cooperative": sum(paths.values()) - gap, "gap_accept": gap}


def floor(by: dict[Key, dict[str, Any]], m: int, seeds: int, share: float) -> dict[str, Any] | None:
    """The no-ramp IDM floor of mainline flow ``m``: ``none`` with ramp flow 0."""
    runs = [by[k] for k in ((m, 0, "none", s, share) for s in range(seeds)) if k in by]
    if not runs:
        return None
    d = [get(r, "main_delay") for r in runs]
    ci = ci95(d)
    return {"mainline_delay": rnd(mean(d)), "ci95": None if ci is None else [rnd(ci[0]), rnd(ci[1])],
            "mainline_speed": rnd(mean([get(r, "main_speed") for r in runs])),
            "mainline_timeLoss": rnd(mean([get(r, "main_timeLoss") for r in runs])), "seeds": len(runs)}


def per_strategy(pairs: list[tuple[dict[str, Any], dict[str, Any]]],
                 f: Callable[[list[dict[str, Any]]], Any]) -> dict[str, Any]:
    """``f`` over each strategy's runs of ``pairs``."""
    return {st: f([p[i] for p in pairs]) for i, st in enumerate(STRATS)}


def kinds(runs: list[dict[str, Any]]) -> dict[str, int]:
    out: dict[str, int] = {}
    for res in runs:
        for c in res["collisions"]:
            out[c.get("kind", "?")] = out.get(c.get("kind", "?"), 0) + 1
    return out


def row(by: dict[Key, dict[str, Any]], m: int, r: int, seeds: int, share: float,
        paper: tuple[float, float, float] | None) -> dict[str, Any]:
    """One flow combination of Table 2 over its seeds."""
    pairs = [(by[(m, r, "none", k, share)], by[(m, r, "preemptive", k, share)]) for k in range(seeds)]
    out: dict[str, Any] = {"mainline": m, "ramp": r}
    for name, key, hib in METRICS:
        out[name] = metric(pairs, key, hib)
    out["collisions"] = per_strategy(pairs, lambda rs: sum(len(x["collisions"]) for x in rs))
    out["collision_kinds"] = kinds([b for _, b in pairs])
    out["emergency_braking"] = per_strategy(pairs, lambda rs: sum(x["emergency_braking"] for x in rs))
    out["hard_braking"] = per_strategy(pairs, hard_braking)
    out["ramp_stops"] = per_strategy(pairs, ramp_stops)
    out["ssm_conflicts"] = per_strategy(pairs, ssm)
    out["total_delay"] = per_strategy(pairs, total_delay)
    out["insertion_backlog"] = per_strategy(pairs, lambda rs: {
        "pending_end": sum(x["pending_end"] for x in rs), "expected": sum(x["expected"] for x in rs),
        "main_departDelay_mean": rnd(mean([get(x, "main_departDelay_mean") for x in rs])),
        "ramp_departDelay_mean": rnd(mean([get(x, "ramp_departDelay_mean") for x in rs])),
        "ramp_departDelay_max": rnd(max([get(x, "ramp_departDelay_max") for x in rs]))})
    out["measured_vehicles"] = per_strategy(pairs, lambda rs: {"main": sum(x["main_n"] for x in rs),
                                                               "ramp": sum(x["ramp_n"] for x in rs)})
    ctl = [b.get("control", {}) for _, b in pairs]
    out["merges"] = merges(ctl)
    out["control"] = merge_control(ctl)
    out["floor"] = floor(by, m, seeds, share)
    if paper is not None:
        out["paper_mainline_delay"] = {"none": paper[0], "preemptive": paper[1], "improvement": paper[2]}
    return out


def sensitivity(by: dict[Key, dict[str, Any]], m: int, r: int, seeds: int,
                shares: tuple[float, ...]) -> list[dict[str, Any]]:
    """Rows at one flow combination for each truck share (seeds 0 … seeds−1)."""
    out = []
    for f in shares:
        pairs = [(by[(m, r, "none", k, f)], by[(m, r, "preemptive", k, f)]) for k in range(seeds)]
        row_: dict[str, Any] = {"mainline": m, "ramp": r, "truck_share": f, "seeds": seeds}
        for name, key, hib in METRICS:
            if name in SENSITIVITY_METRICS:
                row_[name] = metric(pairs, key, hib)
        row_["total_delay"] = per_strategy(pairs, total_delay)
        row_["collisions"] = per_strategy(pairs, lambda rs: sum(len(x["collisions"]) for x in rs))
        row_["hard_braking"] = per_strategy(pairs, hard_braking)
        row_["ssm_conflicts"] = per_strategy(pairs, ssm)
        row_["merges"] = merges([b.get("control", {}) for _, b in pairs])
        out.append(row_)
    return out
