"""Mutation score of the proof suite: which seeded mutants it kills.

    .venv/bin/python benchmarks/mutants.py [NAME ...] [--timeout-ms N] [--controller | --verifier]

Controller mutants (``verify.mutants.CONTROLLER``) are applied in this process and
``prove("reference")`` runs on the mutant's own small set of shapes.  Killed: some
obligation is not ``proved`` (we count counterexample / unknown).  A survivor is
reported with the reason we can tell: its mutated code was never reached on those
shapes, or it was reached and every obligation still holds.  Mutants equivalent for
the proofs (``Mutant.equivalent`` says why) are run and listed but not scored.

Verifier mutants (``verify.mutants.VERIFIER``: faults of the proof machinery, which a
proof of ``reference`` cannot see) are killed when one of the say-no tests they name
fails with the mutant applied (``tests/test_core_mutants.py``, in this process).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path


def verifier(todo: list) -> list[tuple[object, bool]]:
    """Run each verifier mutant's say-no tests with it applied."""
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))
    from test_core_mutants import killed_by

    rows = []
    for m in todo:
        t0 = time.perf_counter()
        by, hits = killed_by(m)
        rows.append((m, bool(by)))
        secs = time.perf_counter() - t0
        print(f"{'KILLED ' if by else 'survived'} {m.name:<36} hits {hits:>4} {secs:5.1f} s"
              f"  by {', '.join(by) or '-'}", flush=True)
    return rows


def controller(todo: list, timeout_ms: int) -> list[tuple[object, object]]:
    """Prove reference with each controller mutant applied on its shapes."""
    from mergeproof.verify.mutants import run

    rows = []
    for m in todo:
        out, _ = run(m, timeout_ms=timeout_ms)
        rows.append((m, out))
        verdict = "KILLED " if out.killed else "survived"
        print(f"{verdict} {m.name:<32} shapes {list(m.shapes)!s:<10} cex {out.counterexample:>2} "
              f"unknown {out.unknown:>2} hits {out.hits:>5} {out.seconds:6.1f} s", flush=True)
        for ob, path, status in out.failing[:4]:
            print(f"           {status:<14} {ob:<16} {' > '.join(path)}")
    return rows


def main(argv: list[str] | None = None) -> int:
    from mergeproof.verify.mutants import CONTROLLER, VERIFIER

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("names", nargs="*", help="mutants to run (default: all)")
    ap.add_argument("--timeout-ms", type=int, default=10_000)
    kind = ap.add_mutually_exclusive_group()
    kind.add_argument("--controller", action="store_true", help="only the controller mutants")
    kind.add_argument("--verifier", action="store_true", help="only the verifier mutants")
    args = ap.parse_args(argv)
    pick = lambda ms: [m for m in ms if not args.names or m.name in args.names]  # noqa: E731
    todo_c = [] if args.verifier else pick(CONTROLLER)
    todo_v = [] if args.controller else pick(VERIFIER)
    if not todo_c and not todo_v:
        print("no such mutant", file=sys.stderr)
        return 2
    t0 = time.perf_counter()
    rows = controller(todo_c, args.timeout_ms)
    scored = [(m, o) for m, o in rows if not m.equivalent]
    killed = [m for m, o in scored if o.killed]
    by_cex = sum(1 for m, o in scored if o.counterexample)
    if rows:
        rate = len(killed) / len(scored) if scored else 0.0
        print(f"\ncontroller kill rate {len(killed)}/{len(scored)} = {rate:.0%} of the non-equivalent "
              f"mutants "
              f"({by_cex} with a confirmed counterexample, {len(killed) - by_cex} by unknown only); "
              f"all {len(rows)} mutants: {sum(o.killed for _, o in rows)} killed")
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
    if todo_v:
        print()
        vrows = verifier(todo_v)
        print(f"\nverifier kill rate {sum(k for _, k in vrows)}/{len(vrows)} (by the default say-no tests)")
    print(f"{time.perf_counter() - t0:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
