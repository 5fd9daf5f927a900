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

from scenarios.experiment import RunSpec
from scenarios.experiment import run as run_one
from scenarios.traffic import MAINLINE_FLOWS, RAMP_FLOWS, TRUCK_SHARE

FORMAT = "mergeproof.table2/1"
FULL_DIR, QUICK_DIR = Path("reports/paper"), Path("reports/paper-quick")
FIG_COMBOS = ((1000, 600), (1400, 600))
WORKERS = 2
# Table 2 of the paper: mainline delay (s) uncontrolled, preemptive, improvement (%).
PAPER_TABLE2 = {
    (1000, 300): (3.59, 0.97, 72.98), (1000, 500): (4.79, 1.30, 72.86), (1000, 600): (4.39, 1.22, 72.21),
    (1400, 300): (6.39, 1.91, 70.11), (1400, 500): (7.63, 2.14, 71.95), (1400, 600): (9.78, 1.72, 82.41),
    (1800, 300): (12.7, 2.07, 83.70), (1800, 500): (17.63, 2.33, 86.78), (1800, 600): (22.55, 2.20, 90.24),
}
# Two-sided 95 % Student t quantiles t_{0.975, df}, df = 1..30 (beyond: normal).
T975 = (12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179, 2.160, 2.145,
        2.131, 2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064, 2.060, 2.056, 2.052, 2.048,
        2.045, 2.042)
DISCUSSION_START, DISCUSSION_END = "<!-- discussion: kept by the generator -->", "<!-- /discussion -->"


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


# --- statistics (pure) -------------------------------------------------------------------


def improvement(nc: float, pc: float, higher_is_better: bool = False) -> float:
    """Eq (36): (1 − pc / nc) × 100; for speeds (pc / nc − 1) × 100."""
    if not (math.isfinite(nc) and math.isfinite(pc)) or nc == 0:
        return math.nan
    return (pc / nc - 1.0) * 100.0 if higher_is_better else (1.0 - pc / nc) * 100.0


def mean(xs: list[float]) -> float:
    ys = [x for x in xs if math.isfinite(x)]
    return sum(ys) / len(ys) if ys else math.nan


def ci95(xs: list[float]) -> list[float] | None:
    """t-interval of the mean of ``xs`` (finite values only); None for fewer than 2."""
    ys = [x for x in xs if math.isfinite(x)]
    n = len(ys)
    if n < 2:
        return None
    m = sum(ys) / n
    s = math.sqrt(sum((y - m) ** 2 for y in ys) / (n - 1))
    t = T975[n - 2] if n - 1 <= len(T975) else 1.960
    return [m - t * s / math.sqrt(n), m + t * s / math.sqrt(n)]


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
        row["control"] = {k: sum(c.get(k, 0) for c in ctl) for k in CONTROL_COUNTS}
        row["control"]["max_divergence_m"] = max(c["max_divergence_m"] for c in ctl)
        row["control"]["paths"] = _sum_counts(c.get("paths", {}) for c in ctl)
        row["control"]["fail_reasons"] = _sum_counts(c.get("fail_reasons", {}) for c in ctl)
        ranks = _sum_counts(c.get("candidate_rank", {}) for c in ctl)
        row["control"]["candidate_rank"] = {k: ranks[k] for k in sorted(ranks, key=int)}
        paper = PAPER_TABLE2[(m, r)]
        row["paper_mainline_delay"] = {"none": paper[0], "preemptive": paper[1], "improvement": paper[2]}
        out.append(row)
    return out


STRATS = ("none", "preemptive")
CONTROL_COUNTS = (
    "decisions", "adopted", "chained", "fallback", "rejected_slow", "rejected_locked", "rejected_cross",
    "rejected_guard", "rejected_long", "rejected_late", "candidate_cap", "held",
    "takeovers", "undefined", "no_candidate", "waited_behind", "gap_accepts", "deferred_merges", "aborts",
    "aborts_guard", "partial_aborts", "aborts_lane", "lane_failures", "merged_plan", "merged_gap",
    "merged_free", "merged_lc2013", "relaxed", "forced_releases", "ramp_vehicles_fallback",
)


def _sum_counts(counts: Any) -> dict[str, int]:
    out: dict[str, int] = {}
    for c in counts:
        for k, v in c.items():
            out[k] = out.get(k, 0) + v
    return dict(sorted(out.items(), key=lambda kv: (-kv[1], kv[0])))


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


def _fmt(x: Any, nd: int = 2) -> str:
    return "–" if x is None else f"{x:.{nd}f}"


def readme(doc: dict[str, Any], old: str | None, wall_s: float) -> str:
    lines = [
        "# Reproduction of the paper's §4 experiment (Table 2)",
        "",
        "Generated by `mergeproof reproduce` from `table2.json` (the discussion section below is hand-written"
        " and kept by the generator).",
        "",
        f"- seeds per combination: **{doc['seeds']}**; measured {doc['duration_s']:.0f} s after"
        f" {doc['warmup_s']:.0f} s warm-up; truck share {doc['truck_share']}; wall time {wall_s:.0f} s.",
        "- delay: Eq (33)–(34) over the measured section (mainline x ∈ [−900, 650] m, L = 1550 m at"
        " v_free = 100 km/h; ramp x ∈ [−350, 650] m: 350 m at 60 km/h + 650 m at 100 km/h);"
        " SUMO timeLoss beside.",
        f"- controller: `strategies/` sha256 {doc.get('controller', {}).get('strategies_sha256', '?')}"
        f" (git {doc.get('controller', {}).get('git_head', '?')}"
        f"{', with uncommitted edits' if doc.get('controller', {}).get('strategies_uncommitted') else ''});"
        f" load average at the start {doc.get('load_start', '?')}, at the end"
        f" {doc.get('load_end', '?')} (2 cores).",
        "- improvement: Eq (36) per seed, averaged; ci95: Student-t 95 % interval of the per-seed improvement"
        " (t_{0.975, K−1} · s / √K), `–` for one seed.",
        "",
        "## Mainline delay (s): ours beside the paper's Table 2",
        "",
        "| mainline | ramp | none (ours) | preemptive (ours) | I % (ours) | ci95 | none (paper) |"
        " preemptive (paper) | I % (paper) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for row in doc["rows"]:
        d, p = row["mainline_delay"], row["paper_mainline_delay"]
        ci = "–" if d["ci95"] is None else f"[{_fmt(d['ci95'][0], 1)}, {_fmt(d['ci95'][1], 1)}]"
        lines.append(f"| {row['mainline']} | {row['ramp']} | {_fmt(d['none'])} | {_fmt(d['preemptive'])} |"
                     f" {_fmt(d['improvement'], 1)} | {ci} | {p['none']} | {p['preemptive']} |"
                     f" {p['improvement']} |")
    lines += ["", "## Other measures (ours; none → preemptive, improvement %)", "",
              "| mainline | ramp | ramp delay (s) | mainline speed (m/s) | ramp speed (m/s) | fuel (kg) |"
              " throughput (veh/h) | collisions | emergency braking |",
              "|---|---|---|---|---|---|---|---|---|"]
    for row in doc["rows"]:
        def cell(k: str, scale: float = 1.0, nd: int = 2, row: dict[str, Any] = row) -> str:
            v = row[k]
            a = None if v["none"] is None else v["none"] * scale
            b = None if v["preemptive"] is None else v["preemptive"] * scale
            return f"{_fmt(a, nd)} → {_fmt(b, nd)} ({_fmt(v['improvement'], 1)})"
        c, e = row["collisions"], row["emergency_braking"]
        lines.append(f"| {row['mainline']} | {row['ramp']} | {cell('ramp_delay')} |"
                     f" {cell('mainline_speed')} | {cell('ramp_speed')} | {cell('fuel', 1e-3, 1)} |"
                     f" {cell('throughput', 1.0, 0)} |"
                     f" {c['none']} / {c['preemptive']} | {e['none']} / {e['preemptive']} |")
    lines += ["", "## Controller bookkeeping (preemptive, summed over seeds)", "",
              "What each mechanism of `scenarios/experiment.py` did (its module docstring defines them)."
              " decisions: times a ramp vehicle was handed to `reference`; adopted (chained: beside"
              " another running plan); fallback: decisions with no adoptable plan; rejected: feasible"
              " plans not adopted (R could not stop before the lane end if blocked at its merge point /"
              " a mainline vehicle would end below v_min / last breakpoint later than"
              " 60 s / locked / conflicting with a running plan / safety net at once);"
              " takeovers: mainline vehicles handed from a running plan to a new one after re-checking"
              " the old plan's gaps; aborts: full (safety net before R merged / blocked lane change) and"
              " partial (one vehicle left the plan); deferred: R's merge retried after a block;"
              " merged by: plan / gap acceptance / LC2013 (forced release); relaxed: released vehicles"
              " given a shorter IDM headway.", "",
              "| mainline | ramp | decisions | adopted (chained) | fallback |"
              " rejected late / slow / long / lock / cross / net | takeovers | aborts net / lane / partial |"
              " deferred |"
              " merged plan / gap / LC2013 | waited behind | relaxed | undefined |"
              " ramp measured (none / pre) | pending at end (none / pre) |",
              "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for row in doc["rows"]:
        k, mv, b = row["control"], row["measured_vehicles"], row["insertion_backlog"]
        rej = (f"{k['rejected_late']} / {k['rejected_slow']} / {k['rejected_long']} / {k['rejected_locked']}"
               f" / {k['rejected_cross']} / {k['rejected_guard']}")
        ab = f"{k['aborts_guard']} / {k['aborts_lane']} / {k['partial_aborts']}"
        how = f"{k['merged_plan']} / {k['merged_gap']} / {k['merged_free']}"
        lines.append(f"| {row['mainline']} | {row['ramp']} | {k['decisions']} |"
                     f" {k['adopted']} ({k['chained']}) | {k['fallback']} | {rej} | {k['takeovers']} |"
                     f" {ab} | {k['deferred_merges']} | {how} |"
                     f" {k['waited_behind']} | {k['relaxed']} | {k['undefined']} |"
                     f" {mv['none']['ramp']} / {mv['preemptive']['ramp']} |"
                     f" {b['none']['pending_end']} / {b['preemptive']['pending_end']} |")
    lines += ["", "## Why decisions end in fallback (first failing check of the §3.2.1 candidate p)", "",
              "`fail_reasons` of `scenarios/experiment.py`: for every decision without an adoptable plan,"
              " the first condition of `strategies.safety` (or `Infeasible` requirement of"
              " `strategies.cases`) that the §3.2.1 candidate p fails; the path names the case.", "",
              "| mainline | ramp | most frequent reasons (count) |", "|---|---|---|"]
    for row in doc["rows"]:
        top = list(row["control"]["fail_reasons"].items())[:5]
        cell = "; ".join(f"{k} ({v})" for k, v in top) or "–"
        lines.append(f"| {row['mainline']} | {row['ramp']} | {cell} |")
    ranks = _sum_counts(row["control"]["candidate_rank"] for row in doc["rows"])
    lines += ["", "§3.2.1 rank of the candidate p of the adopted plans (0 = the §3.2.1 vehicle; all"
              " combinations): " + ", ".join(f"{k}: {ranks[k]}" for k in sorted(ranks, key=int))
              + f"; decisions that stopped at the candidate budget:"
              f" {sum(row['control']['candidate_cap'] for row in doc['rows'])}."]
    lines += ["", "Case paths of the adopted plans (all combinations): " + ", ".join(
        f"`{k}` {v}" for k, v in _sum_counts(row["control"]["paths"] for row in doc["rows"]).items()) + "."]
    lines += ["", "Figures: `fig09-12_*.png` (time–position–speed, outer lane and ramp),"
              " `fig13_mainline_speed.png`, `fig14_mainline_delay.png`.", ""]
    discussion = _discussion(old)
    return "\n".join(lines) + "\n" + discussion + "\n"


def _discussion(old: str | None) -> str:
    if old and DISCUSSION_START in old and DISCUSSION_END in old:
        i, j = old.index(DISCUSSION_START), old.index(DISCUSSION_END) + len(DISCUSSION_END)
        return old[i:j]
    return f"{DISCUSSION_START}\n## Discussion\n\n(to be written)\n{DISCUSSION_END}"


def figures(doc: dict[str, Any], results: list[dict[str, Any]], out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    for res in results:
        s = res["spec"]
        if "trace" not in res:
            continue
        fig, axes = plt.subplots(1, 2, figsize=(12, 4.5), sharey=False)
        panels = ((1, "mainline outer lane"), (0, "ramp / acceleration lane"))
        for ax, (li, name) in zip(axes, panels, strict=True):
            pts = [p for p in res["trace"] if p[3] == li]
            if pts:
                sc = ax.scatter([p[0] for p in pts], [p[1] for p in pts], c=[p[2] * 3.6 for p in pts], s=1,
                                cmap="jet_r", vmin=0, vmax=100)
                fig.colorbar(sc, ax=ax, label="speed (km/h)")
            ax.set_xlabel("time (s)")
            ax.set_ylabel("x (m)")
            ax.set_title(name)
        fig.suptitle(f"{s['strategy']}: mainline {s['mainline']} veh/h/lane, ramp {s['ramp']} veh/h (seed 0)")
        fig.tight_layout()
        fig.savefig(out / f"fig09-12_{s['mainline']}_{s['ramp']}_{s['strategy']}.png", dpi=110)
        plt.close(fig)
    fig, axes = plt.subplots(1, len(FIG_COMBOS), figsize=(12, 4))
    for ax, (m, r) in zip(axes, FIG_COMBOS, strict=True):
        for res in results:
            s = res["spec"]
            if (s["mainline"], s["ramp"]) == (m, r) and s["seed"] == 0:
                ser = res["speed_series"]
                ax.plot([p[0] for p in ser], [p[1] * 3.6 for p in ser], label=s["strategy"])
        ax.set_title(f"mainline {m} – ramp {r}")
        ax.set_xlabel("time after warm-up (s)")
        ax.set_ylabel("mean mainline speed (km/h)")
        ax.legend()
    fig.tight_layout()
    fig.savefig(out / "fig13_mainline_speed.png", dpi=110)
    plt.close(fig)
    fig, ax = plt.subplots(figsize=(11, 4.5))
    labels = [f"{row['mainline']}/{row['ramp']}" for row in doc["rows"]]
    xs = range(len(labels))
    w = 0.2
    series = (("none (ours)", [row["mainline_delay"]["none"] for row in doc["rows"]], -1.5),
              ("preemptive (ours)", [row["mainline_delay"]["preemptive"] for row in doc["rows"]], -0.5),
              ("none (paper)", [row["paper_mainline_delay"]["none"] for row in doc["rows"]], 0.5),
              ("preemptive (paper)", [row["paper_mainline_delay"]["preemptive"] for row in doc["rows"]], 1.5))
    for name, vals, k in series:
        ax.bar([x + k * w for x in xs], [v if v is not None else 0.0 for v in vals], w, label=name)
    ax.set_xticks(list(xs), labels)
    ax.set_xlabel("mainline (veh/h/lane) / ramp (veh/h)")
    ax.set_ylabel("mean mainline delay (s)")
    ax.legend()
    fig.tight_layout()
    fig.savefig(out / "fig14_mainline_delay.png", dpi=110)
    plt.close(fig)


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
