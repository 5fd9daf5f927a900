"""Proof timings on this machine.

    .venv/bin/python benchmarks/prove.py [--shapes 0-8,12] [--workers 2] [--skip-paper]
                                         [--agreement N]

``reference``: the time of each obligation (summed over its instances, on every path
and shape) and the wall-clock total of ``prove("reference")`` — the full run by
default.  ``paper``: for each (obligation, path), the wall-clock time from the start
until its first confirmed counterexample (shapes in order, one process).
``--agreement N`` (default 100000): float against exact ``plan()`` on N seeded random
whole states (``verify.agreement``), the disagreement rate and its unsafe part.
Solver times depend on load: say how busy the machine was when quoting them.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from collections import defaultdict


def parse_shapes(spec: str | None, n: int) -> list[int]:
    if not spec:
        return list(range(n))
    out: list[int] = []
    for part in spec.split(","):
        a, _, b = part.partition("-")
        out += list(range(int(a), int(b or a) + 1))
    return out


def reference(idx: list[int], workers: int) -> None:
    from mergeproof.verify.core.domain import shapes
    from mergeproof.verify.prove import prove

    all_shapes = shapes()
    t0 = time.perf_counter()
    report, results = prove("reference", shape_list=[all_shapes[i] for i in idx], workers=workers)
    wall = time.perf_counter() - t0
    per: dict[str, float] = defaultdict(float)
    count: dict[str, int] = defaultdict(int)
    for e in report["obligations"]:
        per[e["id"]] += e["seconds"]
        count[e["id"]] += e.get("instances", 1)
    print(f"reference on {len(idx)} shapes, workers={workers}")
    print(f"  {'obligation':<16} {'instances':>9} {'seconds':>9}")
    for ob in sorted(per, key=lambda k: -per[k]):
        print(f"  {ob:<16} {count[ob]:>9} {per[ob]:>9.2f}")
    s = report["summary"]
    print(f"  proved {s['proved']}  counterexample {s['counterexample']}  unknown {s['unknown']}")
    for e in report["obligations"]:
        if e["status"] != "proved":
            print(f"    {e['status']:<14} {e['id']:<16} {' > '.join(e['path'])}  {e.get('note', '')[:80]}")
    slow = sorted(results, key=lambda r: -r.seconds)[:5]
    print("  slowest shapes: " + "; ".join(f"{all_shapes.index(r.shape)} {r.seconds:.1f} s" for r in slow))
    print(f"  total wall {wall:.1f} s (sum of obligation times {sum(per.values()):.1f} s)")


def paper(idx: list[int]) -> None:
    """Per (obligation, path): the time from the start of a shape (its exploration
    included) to that shape's first confirmed counterexample, the quickest shape
    counted — what a user waits who searches the shape that shows the defect — and,
    beside it, the time from the start of the whole run (shapes in order)."""
    from mergeproof.verify.core.domain import shapes
    from mergeproof.verify.core.engine import discharge, fresh_context

    all_shapes = shapes()
    first: dict[tuple[str, tuple[str, ...]], tuple[float, int, float]] = {}
    t0 = time.perf_counter()
    for i in idx:
        fresh_context()
        ts = time.perf_counter()
        seen: set[tuple[str, tuple[str, ...]]] = set()
        for f in discharge("paper", all_shapes[i]):
            key = (f.obligation, f.path)
            if f.status != "counterexample" or key in seen:
                continue
            seen.add(key)
            now = time.perf_counter()
            if key not in first or now - ts < first[key][0]:
                first[key] = (now - ts, i, first[key][2] if key in first else now - t0)
    print(f"paper: time to the first counterexample of each (obligation, path), {len(idx)} shapes")
    print(f"  {'in its shape':>12} {'shape':>5} {'from start':>10}")
    for (ob, path), (t, i, tc) in sorted(first.items(), key=lambda kv: -kv[1][0]):
        print(f"  {t:10.2f} s {i:>5} {tc:8.2f} s  {ob:<16} {' > '.join(path)}")
    worst = max((v[0] for v in first.values()), default=0.0)
    print(f"  {len(first)} defects; slowest first counterexample {worst:.2f} s in its shape (target <= 1 s)")
    print(f"  total wall {time.perf_counter() - t0:.1f} s")


def agreement(n: int, workers: int) -> None:
    from mergeproof.verify.agreement import measure

    t0 = time.perf_counter()
    d = measure(n, 0, workers).describe()
    print(f"float vs exact plan() on {d['in_domain']} whole states in the domain (of {d['states']} drawn): "
          f"{d['disagree']} disagree ({100 * d['disagreement_rate']:.4f}%), {d['unsafe']} in the unsafe "
          f"direction, {d['undecided']} undecided; reference cooperates in {100 * d['cooperation_rate']:.1f}%"
          f"  ({time.perf_counter() - t0:.0f} s)")


def main(argv: list[str] | None = None) -> int:
    from mergeproof.verify.core.domain import shapes

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--shapes", help="indices, e.g. 0-8,12 (default: all)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--skip-paper", action="store_true")
    ap.add_argument("--skip-reference", action="store_true")
    ap.add_argument("--agreement", type=int, default=100_000, metavar="N", help="0: skip")
    args = ap.parse_args(argv)
    idx = parse_shapes(args.shapes, len(shapes()))
    print(f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")
    if not args.skip_reference:
        reference(idx, args.workers)
    if args.agreement:
        agreement(args.agreement, args.workers)
    if not args.skip_paper:
        paper(idx)
    return 0


if __name__ == "__main__":
    sys.exit(main())
