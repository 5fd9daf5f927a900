"""``mergeproof reproduce``: the paper's experiment (§4), no control vs preemptive.

Nine flow combinations × {none, preemptive} × K seeds, spread over ≤ 2 spawned
processes (libsumo runs one simulation per process).  Writes ``table2.json``
(``mergeproof.table2/1``), ``README.md`` and the figures to ``reports/paper/`` (full run)
or ``reports/paper-quick/`` (``--quick``, which never touches the full results).

Improvement rates: Eq (36) I = (1 − m_pc / m_nc) × 100 for delays and fuel (lower is
better), (m_pc / m_nc − 1) × 100 for speeds (higher is better).  The row value is the
mean over seeds of the per-seed rate (the two strategies of one seed see the same
demand); ``ci95`` is the t-interval mean ± t_{0.975, K−1} · s / √K of those rates
(null for K = 1).
"""

from __future__ import annotations

import json
import math
import multiprocessing as mp
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from scenarios.experiment import SHIELD_REASONS, RunSpec
from scenarios.experiment import run as run_one
from scenarios.reproduce_report import FIG_COMBOS, figures, readme
from scenarios.reproduce_stats import ci95, improvement, mean, sum_counts
from scenarios.traffic import MAINLINE_FLOWS, RAMP_FLOWS, TRUCK_SHARE

FORMAT = "mergeproof.table2/1"
FULL_DIR, QUICK_DIR = Path("reports/paper"), Path("reports/paper-quick")
WORKERS = 2
# Table 2 of the paper: mainline delay (s) uncontrolled, preemptive, improvement (%).
PAPER_TABLE2 = {
    (1000, 300): (3.59, 0.97, 72.98), (1000, 500): (4.79, 1.30, 72.86), (1000, 600): (4.39, 1.22, 72.21),
    (1400, 300): (6.39, 1.91, 70.11), (1400, 500): (7.63, 2.14, 71.95), (1400, 600): (9.78, 1.72, 82.41),
    (1800, 300): (12.7, 2.07, 83.70), (1800, 500): (17.63, 2.33, 86.78), (1800, 600): (22.55, 2.20, 90.24),
}
# Two-sided 95 % Student t quantiles t_{0.975, df}, df = 1..30 (beyond: normal).


@dataclass(frozen=True)
class Config:
    seeds: int
    warmup: float
    duration: float
    combos: tuple[tuple[int, int], ...]
    out: Path


def config(quick: bool, seeds: int | None) -> Config:
    combos = tuple((m, r) for m in MAINLINE_FLOWS for r in RAMP_FLOWS)
    if quick:
        return Config(seeds or 1, 120.0, 300.0, combos, QUICK_DIR)
    return Config(seeds or 5, 300.0, 3600.0, combos, FULL_DIR)


# --- running -------------------------------------------------------------------------------


def _work(spec: RunSpec) -> dict[str, Any]:
    return run_one(spec)


def specs(cfg: Config) -> list[RunSpec]:
    out = []
    for m, r in cfg.combos:
        for seed in range(cfg.seeds):
            for strategy in ("none", "preemptive"):
                trace = seed == 0 and (m, r) in FIG_COMBOS
                out.append(RunSpec(m, r, strategy, seed, cfg.warmup, cfg.duration, TRUCK_SHARE, trace))
    # Longest first (heavy flows, controlled) so the two workers finish together.
    out.sort(key=lambda s: (-(s.mainline * 2 + s.ramp) * (2 if s.strategy == "preemptive" else 1)))
    return out


def execute(todo: list[RunSpec], workers: int = WORKERS, progress: bool = True) -> list[dict[str, Any]]:
    ctx = mp.get_context("spawn")
    out: list[dict[str, Any]] = []
    with ctx.Pool(min(workers, len(todo))) as pool:
        for i, res in enumerate(pool.imap_unordered(_work, todo), 1):
            out.append(res)
            if progress:
                s = res["spec"]
                print(f"[{i}/{len(todo)}] {s['mainline']}/{s['ramp']} {s['strategy']} seed {s['seed']}: "
                      f"{res['wall_s']:.1f} s, {len(res['collisions'])} collisions",
                      file=sys.stderr, flush=True)
    return out


# --- aggregation -----------------------------------------------------------------------------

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


def _get(res: dict[str, Any], key: str) -> float:
    v = res.get(key, res.get("tripinfo", {}).get(key))
    return float(v) if v is not None else math.nan


def _r(x: float | None, nd: int = 3) -> float | None:
    return None if x is None or not math.isfinite(x) else round(x, nd)


def rows(results: list[dict[str, Any]], cfg: Config) -> list[dict[str, Any]]:
    by: dict[tuple[int, int, str, int], dict[str, Any]] = {}
    for res in results:
        s = res["spec"]
        by[(s["mainline"], s["ramp"], s["strategy"], s["seed"])] = res
    out = []
    for m, r in cfg.combos:
        pairs = [(by[(m, r, "none", k)], by[(m, r, "preemptive", k)]) for k in range(cfg.seeds)]
        row: dict[str, Any] = {"mainline": m, "ramp": r}
        for name, key, hib in METRICS:
            nc = [_get(a, key) for a, _ in pairs]
            pc = [_get(b, key) for _, b in pairs]
            imps = [improvement(a, b, hib) for a, b in zip(nc, pc, strict=True)]
            ci = ci95(imps)
            row[name] = {"none": _r(mean(nc)), "preemptive": _r(mean(pc)), "improvement": _r(mean(imps), 2),
                         "ci95": None if ci is None else [_r(ci[0], 2), _r(ci[1], 2)]}
        per = list(enumerate(STRATS))
        row["collisions"] = {st: sum(len(p[i]["collisions"]) for p in pairs) for i, st in per}
        row["collision_kinds"] = _kinds([b for _, b in pairs])
        row["emergency_braking"] = {st: sum(p[i]["emergency_braking"] for p in pairs) for i, st in per}
        row["insertion_backlog"] = {
            st: {"pending_end": sum(p[i]["pending_end"] for p in pairs),
                 "expected": sum(p[i]["expected"] for p in pairs),
                 "main_departDelay_mean": _r(mean([_get(p[i], "main_departDelay_mean") for p in pairs])),
                 "ramp_departDelay_mean": _r(mean([_get(p[i], "ramp_departDelay_mean") for p in pairs])),
                 "ramp_departDelay_max": _r(max([_get(p[i], "ramp_departDelay_max") for p in pairs]))}
            for i, st in per}
        row["measured_vehicles"] = {st: {"main": sum(p[i]["main_n"] for p in pairs),
                                         "ramp": sum(p[i]["ramp_n"] for p in pairs)} for i, st in per}
        ctl = [b["control"] for _, b in pairs]
        row["control"] = {k: sum(c[k] for c in ctl) for k in CONTROL_COUNTS}
        row["control"]["max_divergence_m"] = max(c["max_divergence_m"] for c in ctl)
        row["control"]["paths"] = sum_counts(c.get("paths", {}) for c in ctl)
        row["control"]["shield"] = {k: sum(c["shield"][k] for c in ctl) for k in SHIELD_REASONS}
        row["control"]["fail_reasons"] = sum_counts(c.get("fail_reasons", {}) for c in ctl)
        ranks = sum_counts(c.get("candidate_rank", {}) for c in ctl)
        row["control"]["candidate_rank"] = {k: ranks[k] for k in sorted(ranks, key=int)}
        paper = PAPER_TABLE2[(m, r)]
        row["paper_mainline_delay"] = {"none": paper[0], "preemptive": paper[1], "improvement": paper[2]}
        out.append(row)
    return out


STRATS = ("none", "preemptive")
CONTROL_COUNTS = (
    "decisions", "out_of_domain", "adopted_out_of_domain", "adopted", "chained", "fallback",
    "rejected_slow", "rejected_locked", "rejected_traffic", "rejected_cross", "rejected_entry",
    "rejected_gate", "rejected_long", "rejected_late", "candidate_cap", "held", "takeovers", "undefined",
    "no_candidate", "waited_behind", "handed_back", "shield_brake_steps", "lane_failures", "merged_plan",
    "relaxed", "ramp_vehicles_fallback",
)


def controller_version() -> dict[str, Any]:
    """Which controller code produced the numbers: a hash of ``strategies/*.py`` as run
    (the working tree, which may hold uncommitted edits) and the git commit."""
    import hashlib
    import subprocess

    root = Path(__file__).resolve().parent.parent
    h = hashlib.sha256()
    for f in sorted((root / "strategies").glob("*.py")):
        h.update(f.name.encode() + b"\0" + f.read_bytes())
    out: dict[str, Any] = {"strategies_sha256": h.hexdigest()[:16]}
    try:
        git = ["git", "-C", str(root)]
        out["git_head"] = subprocess.run([*git, "rev-parse", "--short", "HEAD"], capture_output=True,
                                         text=True, check=True).stdout.strip()
        dirty = subprocess.run([*git, "status", "--porcelain", "--", "strategies"], capture_output=True,
                               text=True, check=True).stdout.strip()
        out["strategies_uncommitted"] = bool(dirty)
    except (OSError, subprocess.CalledProcessError):
        pass
    return out


def _kinds(runs: list[dict[str, Any]]) -> dict[str, int]:
    kinds: dict[str, int] = {}
    for res in runs:
        for c in res["collisions"]:
            kinds[c.get("kind", "?")] = kinds.get(c.get("kind", "?"), 0) + 1
    return kinds


def table(results: list[dict[str, Any]], cfg: Config) -> dict[str, Any]:
    return {
        "format": FORMAT,
        "seeds": cfg.seeds,
        "duration_s": cfg.duration,
        "warmup_s": cfg.warmup,
        "truck_share": TRUCK_SHARE,
        "controller": controller_version(),
        "rows": rows(results, cfg),
        "paper": {"mainline_delay": [{"mainline": m, "ramp": r, "none": v[0], "preemptive": v[1],
                                      "improvement": v[2]} for (m, r), v in PAPER_TABLE2.items()],
                  "note": "Table 2 of the paper gives mainline delays only; ramp delays are not tabulated "
                          "(the text quotes a best ramp improvement of 74.24 %)."},
    }


# --- outputs ---------------------------------------------------------------------------------


def _clean(x: Any) -> Any:
    """JSON without NaN / Infinity: non-finite numbers become null."""
    if isinstance(x, float):
        return x if math.isfinite(x) else None
    if isinstance(x, dict):
        return {k: _clean(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_clean(v) for v in x]
    return x


def _write_json(path: Path, obj: Any) -> None:
    path.write_text(json.dumps(_clean(obj), indent=1, allow_nan=False) + "\n", encoding="utf-8")


def run(args: Any) -> int:
    cfg = config(bool(getattr(args, "quick", False)), getattr(args, "seeds", None))
    load0 = round(os.getloadavg()[0], 2)
    version = controller_version()  # before the workers import strategies/
    t0 = time.perf_counter()
    results = execute(specs(cfg))
    wall = time.perf_counter() - t0
    doc = table(results, cfg)
    doc["controller"] = version
    doc["wall_s"] = round(wall, 1)
    doc["load_start"], doc["load_end"] = load0, round(os.getloadavg()[0], 2)
    cfg.out.mkdir(parents=True, exist_ok=True)
    _write_json(cfg.out / "table2.json", doc)
    runs = [{k: v for k, v in r.items() if k not in ("trace", "speed_series")} for r in results]
    runs.sort(key=lambda r: tuple(r["spec"][k] for k in ("mainline", "ramp", "seed", "strategy")))
    _write_json(cfg.out / "runs.json", runs)
    old_path = cfg.out / "README.md"
    old = old_path.read_text(encoding="utf-8") if old_path.is_file() else None
    old_path.write_text(readme(doc, old, wall), encoding="utf-8")
    figures(doc, results, cfg.out)
    bad = sum(row["collisions"]["preemptive"] for row in doc["rows"])
    if getattr(args, "json", False):
        print(json.dumps(_clean(doc), indent=1))
    else:
        print(f"wrote {cfg.out}/table2.json, README.md, figures ({wall:.0f} s); "
              f"collisions under preemptive: {bad}")
    return 1 if bad else 0


__all__ = ["FORMAT", "PAPER_TABLE2", "ci95", "config", "improvement", "run", "rows", "specs", "table"]
