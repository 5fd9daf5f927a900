"""Cold and warm ``mergeproof check --shapes A-B``: what the content cache saves.

Runs the check twice in a temporary working directory (a copy of the regression corpus,
its own ``reports/`` and an empty ``--cache``), so nothing of the checkout is touched:
first cold (every unit computed), then warm (every unit from the cache).  Prints both
wall times and whether the warm run wrote byte-identical reports, which it must.

    .venv/bin/python -m benchmarks.check_warm [--shapes 0-8]

The issue's target is a warm full ``check`` within 30 s; the cold full run takes about
20 minutes on 2 cores, so the default here is a partial run.
"""

from __future__ import annotations

import argparse
import hashlib
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
CORPUS = ROOT / "scenarios" / "corpus"


def snapshot(reports: Path) -> dict[str, str]:
    """SHA-256 of every file the check wrote, by path."""
    return {p.relative_to(reports).as_posix(): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(reports.rglob("*")) if p.is_file()}


def timed_check(work: Path, shapes: str, cache: Path) -> tuple[float, int, dict[str, str]]:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(x for x in (str(ROOT), env.get("PYTHONPATH", "")) if x)
    shutil.rmtree(work / "reports", ignore_errors=True)
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-m", "mergeproof", "check", "--shapes", shapes, "--cache",
                           str(cache)], cwd=work, env=env, capture_output=True,
                          check=False)
    took = time.perf_counter() - t0
    if proc.returncode not in (0, 1):
        raise SystemExit(f"check exited {proc.returncode}: {proc.stdout.decode()[-500:]}")
    out = snapshot(work / "reports")
    # Exit 1 is also what a crash gives: only a run that wrote its report counts.
    if "verification.json" not in out or b"Traceback" in proc.stderr:
        raise SystemExit(f"check wrote no report: {proc.stderr.decode()[-800:]}")
    out["<stdout>"] = hashlib.sha256(proc.stdout).hexdigest()
    return took, proc.returncode, out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--shapes", default="0-8", metavar="A-B", help="shape range (default 0-8)")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory(prefix="mergeproof-warm-") as tmp:
        work = Path(tmp)
        shutil.copytree(CORPUS, work / "scenarios" / "corpus")
        cache = work / "cache"
        cold, rc_cold, a = timed_check(work, args.shapes, cache)
        warm, rc_warm, b = timed_check(work, args.shapes, cache)
        entries = sum(1 for p in cache.rglob("*.pickle"))
    same = a == b
    print(f"check --shapes {args.shapes}: cold {cold:.1f} s (exit {rc_cold}), warm {warm:.1f} s "
          f"(exit {rc_warm}), {entries} cache entries; reports and stdout byte-identical: "
          f"{'yes' if same else 'NO'} ({len(a) - 1} files)")
    if not same:
        diff = sorted(k for k in a.keys() | b.keys() if a.get(k) != b.get(k))
        print("  differ: " + ", ".join(diff[:10]))
        raise SystemExit(1)


if __name__ == "__main__":
    main()
