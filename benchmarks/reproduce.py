"""Cost of ``mergeproof reproduce`` on this machine.

1. Controlled / uncontrolled time for ONE combination (default 1400/600, seed 0, the full
   run's 300 s warm-up + 3600 s): both strategies in this one process, one after the
   other, wall time and the time spent inside ``simulationStep`` (target ratio ≤ 2), and
   the same ``none`` run with SUMO's ssm device on every vehicle (its cost).
2. Wall time of the full run (main table, no-ramp floors, truck-share sensitivity, ssm
   device on the first seeds; ≤ 2 workers, target ≤ 15 min): the measured ``wall_s`` of
   ``reports/paper/table2.json`` if it exists; with ``--estimate`` (or without that file) an
   ESTIMATE: seed 0 of every distinct run of the full configuration is measured on the 2
   workers and every run of the full configuration costs its seed-0 counterpart's wall time
   (less the ssm device's share of the stepping time for runs without it), spread over
   2 workers.

The load average is printed before and after: other jobs on the 2 cores inflate both.

    .venv/bin/python -m benchmarks.reproduce [--combo 1400 600] [--estimate] [--seeds 5]
"""

from __future__ import annotations

import argparse
import json
import os
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

from mergeproof.scenarios import reproduce
from mergeproof.scenarios.experiment import RunSpec, run


def ratio(mainline: int, ramp: int, warmup: float, duration: float) -> dict[str, float]:
    out: dict[str, float] = {}
    for strategy, ssm in (("none", False), ("preemptive", False), ("none", True)):
        name = strategy + ("_ssm" if ssm else "")
        t0 = time.perf_counter()
        res = run(RunSpec(mainline, ramp, strategy, 0, warmup, duration, ssm=ssm))
        out[f"{name}_wall_s"] = time.perf_counter() - t0
        out[f"{name}_step_s"] = res["step_time_s"]
        out[f"{name}_control_s"] = res.get("control_time_s", 0.0)
        # in_domain of every decision (SPEC §3), inside the controller's time.
        out[f"{name}_domain_s"] = res.get("domain_time_s", 0.0)
        out[f"{name}_decisions"] = res.get("control", {}).get("decisions", 0)
        out[f"{name}_collisions"] = len(res["collisions"])
    out["ratio_wall"] = out["preemptive_wall_s"] / out["none_wall_s"]
    out["ssm_step_ratio"] = out["none_ssm_step_s"] / out["none_step_s"]
    return out


def estimate(seeds: int, ssm_step_ratio: float) -> dict[str, Any]:
    """The full run's wall time from seed 0 of each of its distinct runs (module docstring)."""
    cfg = reproduce.config(False, seeds)
    full = reproduce.specs(cfg)
    probes = {(s.mainline, s.ramp, s.strategy, s.truck_share): replace(s, seed=0, trace=False, ssm=True)
              for s in full}
    t0 = time.perf_counter()
    measured = reproduce.execute(list(probes.values()), progress=False)
    probe_wall = time.perf_counter() - t0
    cost = {}
    for res in measured:
        s = res["spec"]
        step = float(res["step_time_s"])
        cost[(s["mainline"], s["ramp"], s["strategy"], s["truck_share"])] = (float(res["wall_s"]), step)
    total = 0.0
    kinds: dict[str, float] = {}
    for s in full:
        wall, step = cost[(s.mainline, s.ramp, s.strategy, s.truck_share)]
        c = wall if s.ssm else wall - step * (1.0 - 1.0 / ssm_step_ratio)
        kind = "floor" if s.ramp == 0 else ("sensitivity" if s.truck_share != cfg.truck_share else "main")
        kinds[kind] = kinds.get(kind, 0.0) + c
        total += c
    return {"runs": len(full), "probe_runs": len(probes), "probe_wall_s": probe_wall,
            "estimate_s": total / reproduce.WORKERS, "by_kind_worker_s": kinds}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--combo", type=int, nargs=2, default=(1400, 600), metavar=("MAIN", "RAMP"))
    ap.add_argument("--estimate", action="store_true", help="estimate the full run from one seed")
    ap.add_argument("--seeds", type=int, default=5)
    args = ap.parse_args()
    print(f"load average before: {os.getloadavg()[0]:.2f} (2 cores)")
    r = ratio(args.combo[0], args.combo[1], 300.0, 3600.0)
    print(f"combination {args.combo[0]}/{args.combo[1]}, 3900 s simulated each:")
    for st in ("none", "preemptive", "none_ssm"):
        print(f"  {st:10s} {r[st + '_wall_s']:7.1f} s wall ({r[st + '_step_s']:.1f} s in simulationStep,"
              f" {r[st + '_control_s']:.1f} s in the controller, of which {r[st + '_domain_s']:.1f} s in"
              f" in_domain over {r[st + '_decisions']} decisions; {r[st + '_collisions']} collisions)")
    print(f"  controlled / uncontrolled = {r['ratio_wall']:.2f} (target <= 2);"
          f" ssm device: stepping time x {r['ssm_step_ratio']:.2f}")
    table = Path("reports/paper/table2.json")
    if table.is_file() and not args.estimate:
        doc = json.loads(table.read_text(encoding="utf-8"))
        print(f"full run (measured, {doc['seeds']} seeds): {doc.get('wall_s', float('nan')) / 60:.1f} min"
              f" (target <= 15 min; load average {doc.get('load_start', '?')} at its start,"
              f" {doc.get('load_end', '?')} at its end); per run: {doc.get('run_seconds', '?')}")
    else:
        est = estimate(args.seeds, r["ssm_step_ratio"])
        print(f"full run ESTIMATED from seed 0 of its {est['probe_runs']} distinct runs"
              f" ({est['probe_wall_s']:.0f} s): {est['runs']} runs, {est['estimate_s'] / 60:.1f} min"
              f" on {reproduce.WORKERS} workers (target <= 15 min); worker seconds by kind:"
              f" {', '.join(f'{k} {v:.0f}' for k, v in sorted(est['by_kind_worker_s'].items()))}")
    print(f"load average after: {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
