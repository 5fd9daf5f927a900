"""Mutation score of the proof suite: which seeded mutants of ``reference`` it kills.

    .venv/bin/python benchmarks/mutants.py [NAME ...] [--timeout-ms N]

Each mutant (``verify.mutants.MUTANTS``) is applied in this process and
``prove("reference")`` runs on the mutant's own small set of shapes.  Killed: some
obligation is not ``proved`` (we count counterexample / unknown).  A survivor is
reported with the reason we can tell: its mutated code was never reached on those
shapes, or it was reached and every obligation still holds.  Mutants equivalent for
the proofs (``Mutant.equivalent`` says why) are run and listed but not scored.
"""

from __future__ import annotations

import argparse
import sys
import time


def main(argv: list[str] | None = None) -> int:
    from verify.mutants import MUTANTS, run

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("names", nargs="*", help="mutants to run (default: all)")
    ap.add_argument("--timeout-ms", type=int, default=10_000)
    args = ap.parse_args(argv)
    todo = [m for m in MUTANTS if not args.names or m.name in args.names]
    if not todo:
        print("no such mutant", file=sys.stderr)
        return 2
    t0 = time.perf_counter()
    rows = []
    for m in todo:
        out, _ = run(m, timeout_ms=args.timeout_ms)
        rows.append((m, out))
        verdict = "KILLED " if out.killed else "survived"
        print(f"{verdict} {m.name:<32} shapes {list(m.shapes)!s:<10} cex {out.counterexample:>2} "
              f"unknown {out.unknown:>2} hits {out.hits:>5} {out.seconds:6.1f} s", flush=True)
        for ob, path, status in out.failing[:4]:
            print(f"           {status:<14} {ob:<16} {' > '.join(path)}")
    scored = [(m, o) for m, o in rows if not m.equivalent]
    killed = [m for m, o in scored if o.killed]
    by_cex = sum(1 for m, o in scored if o.counterexample)
    rate = len(killed) / len(scored) if scored else 0.0
    print(f"\nkill rate {len(killed)}/{len(scored)} = {rate:.0%} of the non-equivalent mutants "
          f"({by_cex} with a confirmed counterexample, {len(killed) - by_cex} by unknown only); "
          f"all {len(rows)} mutants: {sum(o.killed for _, o in rows)} killed; "
          f"{time.perf_counter() - t0:.0f} s")
    surv = [(m, o) for m, o in scored if not o.killed]
    if surv:
        print("survivors:")
    for m, o in surv:
        why = "mutated code never reached on these shapes" if o.hits == 0 else \
            "reached, every obligation proved"
        print(f"  {m.name:<32} {why}; expected: {m.expect}")
    eq = [(m, o) for m, o in rows if m.equivalent]
    if eq:
        print("equivalent for the proofs (not scored):")
    for m, o in eq:
        print(f"  {m.name:<32} {'killed' if o.killed else 'survived'}; {m.equivalent}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
