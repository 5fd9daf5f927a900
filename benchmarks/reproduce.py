"""Cost of ``mergeproof reproduce`` on this machine.

1. Controlled / uncontrolled time for ONE combination (default 1400/600, seed 0, the full
   run's 300 s warm-up + 3600 s): both strategies in this one process, one after the
   other, wall time and the time spent inside ``simulationStep`` (target ratio ≤ 2).
2. Wall time of the full run (9 combos × 2 strategies × K seeds on ≤ 2 workers, target
   ≤ 15 min): the measured ``wall_s`` of ``reports/paper/table2.json`` if it exists;
   with ``--estimate`` (or without that file) an ESTIMATE from measuring one seed of
   all 18 runs on the 2 workers, scaled by K.

The load average is printed before and after: other jobs on the 2 cores inflate both.

    .venv/bin/python -m benchmarks.reproduce [--combo 1400 600] [--estimate] [--seeds 5]
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

from scenarios import reproduce
from scenarios.experiment import RunSpec, run


def ratio(mainline: int, ramp: int, warmup: float, duration: float) -> dict[str, float]:
    out: dict[str, float] = {}
    for strategy in ("none", "preemptive"):
        t0 = time.perf_counter()
        res = run(RunSpec(mainline, ramp, strategy, 0, warmup, duration))
        out[f"{strategy}_wall_s"] = time.perf_counter() - t0
        out[f"{strategy}_step_s"] = res["step_time_s"]
        out[f"{strategy}_control_s"] = res.get("control_time_s", 0.0)
        # in_domain of every decision (SPEC §3), inside the controller's time.
        out[f"{strategy}_domain_s"] = res.get("domain_time_s", 0.0)
        out[f"{strategy}_decisions"] = res.get("control", {}).get("decisions", 0)
        out[f"{strategy}_collisions"] = len(res["collisions"])
    out["ratio_wall"] = out["preemptive_wall_s"] / out["none_wall_s"]
    return out


def estimate(seeds: int) -> float:
    cfg = reproduce.config(False, 1)
    t0 = time.perf_counter()
    reproduce.execute(reproduce.specs(cfg), progress=False)
    return (time.perf_counter() - t0) * seeds


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--combo", type=int, nargs=2, default=(1400, 600), metavar=("MAIN", "RAMP"))
    ap.add_argument("--estimate", action="store_true", help="estimate the full run from one seed")
    ap.add_argument("--seeds", type=int, default=5)
    args = ap.parse_args()
    print(f"load average before: {os.getloadavg()[0]:.2f} (2 cores)")
    r = ratio(args.combo[0], args.combo[1], 300.0, 3600.0)
    print(f"combination {args.combo[0]}/{args.combo[1]}, 3900 s simulated each:")
    for st in ("none", "preemptive"):
        print(f"  {st:10s} {r[st + '_wall_s']:7.1f} s wall ({r[st + '_step_s']:.1f} s in simulationStep,"
              f" {r[st + '_control_s']:.1f} s in the controller, of which {r[st + '_domain_s']:.1f} s in"
              f" in_domain over {r[st + '_decisions']} decisions; {r[st + '_collisions']} collisions)")
    print(f"  controlled / uncontrolled = {r['ratio_wall']:.2f} (target <= 2)")
    table = Path("reports/paper/table2.json")
    if table.is_file() and not args.estimate:
        doc = json.loads(table.read_text(encoding="utf-8"))
        print(f"full run (measured, {doc['seeds']} seeds): {doc.get('wall_s', float('nan')) / 60:.1f} min"
              f" (target <= 15 min; load average {doc.get('load_start', '?')} at its start,"
              f" {doc.get('load_end', '?')} at its end)")
    else:
        est = estimate(args.seeds)
        print(f"full run ESTIMATED from one seed x {args.seeds}: {est / 60:.1f} min (target <= 15 min)")
    print(f"load average after: {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
