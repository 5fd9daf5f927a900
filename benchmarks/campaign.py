"""Replay throughput of a campaign: scenarios/s in this process, on 2 worker processes and on a
Dask ``LocalCluster`` of 2 worker processes (``scenarios.campaign``), and whether the three
give the same results.

The scenarios are the regression corpus (``scenarios/corpus``, corner files included),
copied ``--copies`` times under other names so that each run has enough work to spread.
Each figure includes starting the pool (spawned processes import libsumo and start it).

    .venv/bin/python -m benchmarks.campaign [--copies 3] [--controller reference]
"""

from __future__ import annotations

import argparse
import json
import shutil
import tempfile
import time
from pathlib import Path

from mergeproof.scenarios.campaign import campaign, dask_campaign
from mergeproof.scenarios.replay import replay_files

CORPUS = Path(__file__).resolve().parent.parent / "scenarios" / "corpus"


def copies(n: int, into: Path) -> list[str]:
    """The corpus files ``n`` times over, each copy a file of its own."""
    out = []
    for k in range(n):
        for p in sorted(CORPUS.rglob("*.json")):
            q = into / f"{k:02d}-{p.parent.name}-{p.name}"
            shutil.copyfile(p, q)
            out.append(str(q))
    return out


def timed(label: str, files: list[str], controller: str, ctx) -> tuple[float, str]:  # noqa: ANN001
    t0 = time.perf_counter()
    with ctx as pool:
        res = replay_files(files, controller, None, pool)
    wall = time.perf_counter() - t0
    print(f"  {label:<28} {wall:7.1f} s  {len(files) / wall:6.2f} scenarios/s", flush=True)
    # The results without the file names (the copies differ only there).
    return wall, json.dumps([{k: v for k, v in r.items() if k != "source"} for r in res], sort_keys=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--copies", type=int, default=3)
    ap.add_argument("--controller", default="reference")
    args = ap.parse_args()
    from distributed import LocalCluster

    with tempfile.TemporaryDirectory() as tmp:
        files = copies(args.copies, Path(tmp))
        print(f"replay of {len(files)} scenarios with {args.controller}:")
        _, one = timed("1 worker (in-process)", files, args.controller, campaign(1))
        _, two = timed("2 worker processes", files, args.controller, campaign(2))
        t0 = time.perf_counter()
        with LocalCluster(n_workers=2, processes=True, threads_per_worker=1, dashboard_address=None) as cl:
            up = time.perf_counter() - t0
            _, dask = timed("Dask LocalCluster, 2 workers", files, args.controller,
                            dask_campaign(cl.scheduler_address))
        print(f"  (the LocalCluster took {up:.1f} s to start, not counted above)")
        print(f"  same results: 2 workers {two == one}, Dask {dask == one}")


if __name__ == "__main__":
    main()
