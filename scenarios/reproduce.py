"""``mergeproof reproduce``: the paper's experiment (§4), no control vs preemptive.

Nine flow combinations × {none, preemptive} × K seeds, plus the no-ramp floor (``none``
with ramp flow 0 at each mainline flow, the same K seeds) and the truck-share sensitivity
(one combination, both strategies, ``SENSITIVITY_SHARES``, the first ``sens_seeds`` seeds;
the runs it shares with the main table are not repeated), spread over ≤ 2 spawned
processes (libsumo runs one simulation per process; ``--workers``, or a Dask cluster with
``--scheduler``).  SUMO's ssm device equips every
vehicle in the first ``ssm_seeds`` seeds of the main table and of the sensitivity runs
(``scenarios.experiment.ssm``).  Writes
``table2.json`` (``mergeproof.table2/1``), ``README.md`` and the figures to
``reports/paper/`` (full run) or ``reports/paper-quick/`` (``--quick``, which never touches
the full results).

Cost (full run, 2 workers; measured per run at --quick settings and scaled): the floors add
≈ 70 s, the sensitivity (3 seeds, 2 extra shares) ≈ 80 s plus 4 preemptive runs at the
controller's cost, and the ssm device ≈ 2× SUMO's stepping time in each run that carries it,
≈ 90 s per seed of the main table.  Hence ``ssm_seeds`` = 1 and ``sens_seeds`` = 1 for the
full run (3 seeds of 900 s measured: ``config``); raise them when time allows.

Improvement rates: Eq (36) in both readings, per-seed mean with its t-interval and ratio
of the means with Fieller's interval (``scenarios.reproduce_stats``); aggregation in
``scenarios.reproduce_rows``.
"""

from __future__ import annotations

import json
import math
import os
import sys
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from mergeproof.scenarios.campaign import DEFAULT_WORKERS, campaign
from mergeproof.scenarios.errors import InputError
from mergeproof.scenarios.experiment import RunSpec
from mergeproof.scenarios.experiment import run as run_one
from mergeproof.scenarios.files import OUT_ROOT
from mergeproof.scenarios.reproduce_figures import FIG_COMBOS, figures
from mergeproof.scenarios.reproduce_report import readme
from mergeproof.scenarios.reproduce_rows import index, row, sensitivity
from mergeproof.scenarios.reproduce_stats import ci95, improvement
from mergeproof.scenarios.traffic import MAINLINE_FLOWS, RAMP_FLOWS, TRUCK_SHARE
from mergeproof.strategies.controllers import REFERENCE
from mergeproof.strategies.params import DEFAULT

FORMAT = "mergeproof.table2/1"
FULL_DIR, QUICK_DIR = Path("reports/paper"), Path("reports/paper-quick")
OWN = REFERENCE.name  # the controller of the committed run; another one writes under OUT_ROOT
WORKERS = DEFAULT_WORKERS["reproduce"]
# Table 2 of the paper: mainline delay (s) uncontrolled, preemptive, improvement (%).
PAPER_TABLE2 = {
    (1000, 300): (3.59, 0.97, 72.98), (1000, 500): (4.79, 1.30, 72.86), (1000, 600): (4.39, 1.22, 72.21),
    (1400, 300): (6.39, 1.91, 70.11), (1400, 500): (7.63, 2.14, 71.95), (1400, 600): (9.78, 1.72, 82.41),
    (1800, 300): (12.7, 2.07, 83.70), (1800, 500): (17.63, 2.33, 86.78), (1800, 600): (22.55, 2.20, 90.24),
}
SENSITIVITY_COMBO = (1400, 500)
SENSITIVITY_SHARES = (0.0, 0.2, 0.4)
TRUCK_SHARE_MAX = 0.5  # mainline trucks all use the outer lane, whose truck share is 2 f
# Keys of table2.json that measure this machine, not the experiment (left out of byte comparisons).
TIMING_KEYS = ("wall_s", "load_start", "load_end", "run_seconds")


@dataclass(frozen=True)
class Config:
    """What one ``mergeproof reproduce`` runs."""

    seeds: int
    warmup: float
    duration: float
    combos: tuple[tuple[int, int], ...]
    out: Path
    truck_share: float = TRUCK_SHARE
    sens_seeds: int = 3  # seeds of each sensitivity row
    ssm_seeds: int = 1  # seeds of the main table (and sensitivity) that carry the ssm device
    sens_combo: tuple[int, int] = SENSITIVITY_COMBO
    sens_shares: tuple[float, ...] = SENSITIVITY_SHARES


def truck_share(value: Any) -> float:
    """``--truck-share``: a number in [0, 0.5]; anything else is an ``InputError``."""
    if value is None:
        return TRUCK_SHARE
    try:
        f = float(value)
    except (TypeError, ValueError):
        f = math.nan
    if not 0.0 <= f <= TRUCK_SHARE_MAX:
        raise InputError("--truck-share", repr(value), f"must be a number in [0, {TRUCK_SHARE_MAX}]"
                         " (mainline trucks all use the outer lane, whose truck share is twice it)")
    return f


def config(quick: bool, seeds: int | None, share: float = TRUCK_SHARE) -> Config:
    combos = tuple((m, r) for m in MAINLINE_FLOWS for r in RAMP_FLOWS)
    if quick:
        k = seeds or 1
        return Config(k, 120.0, 300.0, combos, QUICK_DIR, share, min(k, 1), min(k, 1))
    # 15 min measured, not the hour of earlier runs (the paper fixes no duration): with
    # every waiting ramp vehicle decided every second, the controlled heavy-flow runs
    # cost about 0.2 s of wall time per simulated second (the full run of a71cd4c: 271 s per
    # preemptive run of 1200 s, 3.8 s uncontrolled; benchmarks/reproduce.py).
    k = seeds or 3
    return Config(k, 300.0, 900.0, combos, FULL_DIR, share, min(k, 1), min(k, 1))


# --- running -------------------------------------------------------------------------------


def _work(unit: tuple[RunSpec, str]) -> dict[str, Any]:
    spec, controller = unit
    return run_one(spec, controller=controller)


def _label(unit: tuple[RunSpec, str]) -> str:
    s, _ = unit
    return f"run {s.mainline}/{s.ramp} {s.strategy} seed {s.seed} trucks {s.truck_share}"


def specs(cfg: Config) -> list[RunSpec]:
    """Every run: the main table, the floors and the sensitivity rows, each run once."""
    want: dict[tuple[int, int, str, int, float], RunSpec] = {}

    def add(m: int, r: int, strategy: str, seed: int, share: float, trace: bool, ssm: bool) -> None:
        key = (m, r, strategy, seed, share)
        old = want.get(key)
        if old is not None:
            trace, ssm = trace or old.trace, ssm or old.ssm
        want[key] = RunSpec(m, r, strategy, seed, cfg.warmup, cfg.duration, share, trace, ssm)

    for m, r in cfg.combos:
        for seed in range(cfg.seeds):
            for strategy in ("none", "preemptive"):
                add(m, r, strategy, seed, cfg.truck_share, seed == 0 and (m, r) in FIG_COMBOS,
                    seed < cfg.ssm_seeds)
    for m in sorted({m for m, _ in cfg.combos}):
        for seed in range(cfg.seeds):
            add(m, 0, "none", seed, cfg.truck_share, False, False)
    m, r = cfg.sens_combo
    for share in cfg.sens_shares:
        for seed in range(cfg.sens_seeds):
            for strategy in ("none", "preemptive"):
                add(m, r, strategy, seed, share, False, seed < cfg.ssm_seeds)
    out = list(want.values())
    # Longest first (heavy flows, controlled, with the ssm device) so the two workers finish together.
    out.sort(key=lambda s: (-(s.mainline * 2 + s.ramp) * (3 if s.strategy == "preemptive" else 1)
                            * (1.5 if s.ssm else 1.0), s.mainline, s.ramp, s.strategy, s.seed, s.truck_share))
    return out


def execute(todo: list[RunSpec], workers: int = WORKERS, progress: bool = True,
            scheduler: str | None = None, controller: str = OWN) -> list[dict[str, Any]]:
    """Every run, one work unit each (``scenarios.campaign``), results in ``todo`` order:
    a run's seed is in its spec, so no result depends on the worker that ran it.
    ``preemptive`` plans with ``controller`` (an id or ``package.module:attr``)."""
    out: list[dict[str, Any]] = []
    with campaign(min(workers, len(todo)), scheduler) as pool:
        for i, res in enumerate(pool.map(_work, [(s, controller) for s in todo], _label), 1):
            out.append(res)
            if progress:
                s = res["spec"]
                print(f"[{i}/{len(todo)}] {s['mainline']}/{s['ramp']} {s['strategy']} seed {s['seed']}"
                      f" trucks {s['truck_share']}{' ssm' if s.get('ssm') else ''}: "
                      f"{res['wall_s']:.1f} s, {len(res['collisions'])} collisions",
                      file=sys.stderr, flush=True)
    return out


# --- aggregation -----------------------------------------------------------------------------


def rows(results: list[dict[str, Any]], cfg: Config) -> list[dict[str, Any]]:
    by = index(results)
    return [row(by, m, r, cfg.seeds, cfg.truck_share, PAPER_TABLE2.get((m, r))) for m, r in cfg.combos]


def controller_version(controller: str = OWN) -> dict[str, Any]:
    """Which controller code produced the numbers: its spec, a hash of ``strategies/*.py``
    as run (the working tree, which may hold uncommitted edits), the git commit, and for a
    controller by import path the hash of its module file."""
    import hashlib
    import importlib.util
    import subprocess

    root = Path(__file__).resolve().parent.parent
    h = hashlib.sha256()
    for f in sorted((root / "strategies").glob("*.py")):
        h.update(f.name.encode() + b"\0" + f.read_bytes())
    out: dict[str, Any] = {"spec": controller, "strategies_sha256": h.hexdigest()[:16]}
    module, sep, _ = controller.partition(":")
    found = importlib.util.find_spec(module) if sep else None
    if found is not None and found.origin and Path(found.origin).is_file():
        out["module_sha256"] = hashlib.sha256(Path(found.origin).read_bytes()).hexdigest()[:16]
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


def table(results: list[dict[str, Any]], cfg: Config) -> dict[str, Any]:
    return {
        "format": FORMAT,
        "seeds": cfg.seeds,
        "duration_s": cfg.duration,
        "warmup_s": cfg.warmup,
        "truck_share": cfg.truck_share,
        "ssm_seeds": cfg.ssm_seeds,
        "decel_limits": {k: float(v.decel) for k, v in DEFAULT.types.items()},
        "controller": controller_version(),
        "rows": rows(results, cfg),
        "sensitivity": sensitivity(index(results), *cfg.sens_combo, cfg.sens_seeds, cfg.sens_shares),
        "run_seconds": run_seconds(results),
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


def run_seconds(results: list[dict[str, Any]]) -> dict[str, Any]:
    """Measured cost of the runs by kind (wall seconds: excluded from byte comparisons)."""
    kinds: dict[str, list[float]] = {}
    for res in results:
        s = res["spec"]
        kind = "floor" if s["ramp"] == 0 else s["strategy"] + ("+ssm" if s.get("ssm") else "")
        kinds.setdefault(kind, []).append(float(res["wall_s"]))
    out: dict[str, Any] = {
        k: {"runs": len(v), "total_s": round(sum(v), 1), "mean_s": round(sum(v) / len(v), 2)}
        for k, v in sorted(kinds.items())}
    out["ssm_step_ratio"] = ssm_step_ratio(results)
    return out


def ssm_step_ratio(results: list[dict[str, Any]]) -> float | None:
    """Mean over (combination, strategy, truck share) with runs both with and without the ssm
    device of mean step time with / mean step time without; None if there is no such pair."""
    acc: dict[tuple[Any, ...], dict[bool, list[float]]] = {}
    for res in results:
        s = res["spec"]
        key = (s["mainline"], s["ramp"], s["strategy"], s["truck_share"])
        acc.setdefault(key, {True: [], False: []})[bool(s.get("ssm"))].append(float(res["step_time_s"]))
    ratios = [sum(d[True]) / len(d[True]) / (sum(d[False]) / len(d[False]))
              for d in acc.values() if d[True] and d[False] and sum(d[False]) > 0]
    return round(sum(ratios) / len(ratios), 2) if ratios else None


def run(args: Any) -> int:
    share = truck_share(getattr(args, "truck_share", None))
    controller = getattr(args, "controller", None) or OWN
    cfg = config(bool(getattr(args, "quick", False)), getattr(args, "seeds", None), share)
    if controller != OWN:  # reports/paper is this project's committed run of reference
        cfg = replace(cfg, out=OUT_ROOT / "reproduce" / controller / cfg.out.name)
    load0 = round(os.getloadavg()[0], 2)
    version = controller_version(controller)  # before the workers import strategies/
    t0 = time.perf_counter()
    workers = getattr(args, "workers", None) or WORKERS
    results = execute(specs(cfg), workers, scheduler=getattr(args, "scheduler", None), controller=controller)
    wall = time.perf_counter() - t0
    doc = table(results, cfg)
    doc["controller"] = version
    doc["wall_s"] = round(wall, 1)
    doc["load_start"], doc["load_end"] = load0, round(os.getloadavg()[0], 2)
    cfg.out.mkdir(parents=True, exist_ok=True)
    _write_json(cfg.out / "table2.json", doc)
    runs = [{k: v for k, v in r.items() if k not in ("trace", "speed_series")} for r in results]
    order = ("mainline", "ramp", "truck_share", "seed", "strategy")
    runs.sort(key=lambda r: tuple(r["spec"][k] for k in order))
    _write_json(cfg.out / "runs.json", runs)
    (cfg.out / "README.md").write_text(readme(doc, wall), encoding="utf-8")
    figures(doc, results, cfg.out)
    bad = sum(row["collisions"]["preemptive"] for row in doc["rows"])
    if getattr(args, "json", False):
        print(json.dumps(_clean(doc), indent=1))
    else:
        print(f"wrote {cfg.out}/table2.json, README.md, figures ({wall:.0f} s); "
              f"collisions under preemptive: {bad}")
    return 1 if bad else 0


__all__ = ["FORMAT", "PAPER_TABLE2", "TIMING_KEYS", "ci95", "config", "improvement", "run", "rows", "specs",
           "table", "truck_share"]
