"""``mergeproof replay``: replay scenario files in SUMO and print one line (or the SPEC §5
object) per file.

libsumo is imported inside ``run``, so that loading the CLI never pays for it.
"""

from __future__ import annotations

import argparse
import sys
from typing import Any, TextIO

from .cli import print_json

# SPEC §5 keys, in SPEC order: `--json` prints exactly these.
REPLAY_KEYS = (
    "format",
    "scenario",
    "controller",
    "sumo",
    "path",
    "verdict",
    "merged",
    "merge_time",
    "merge_x",
    "min_gap",
    "collisions",
    "gap_violations",
    "emergency_braking",
    "decisions",
    "shield",
    "plan_divergence_m",
)
PROGRESS_THRESHOLD = 5


class _Progress:
    """A one-line progress bar on stderr, only for a person watching a long replay."""

    def __init__(self, stream: TextIO, width: int = 30) -> None:
        self.stream = stream
        self.width = width

    def __call__(self, done: int, total: int) -> None:
        filled = self.width * done // max(total, 1)
        self.stream.write(f"\r[{'#' * filled}{'.' * (self.width - filled)}] {done}/{total}")
        if done >= total:
            self.stream.write("\n")
        self.stream.flush()


def _min_gap_text(result: dict[str, Any]) -> str:
    gap = result.get("min_gap")
    value = gap.get("value") if isinstance(gap, dict) else None
    return "min_gap=n/a" if value is None else f"min_gap={value:.2f}m"


def run(args: argparse.Namespace) -> int:
    from mergeproof.scenarios.files import collect
    from mergeproof.scenarios.replay import replay_files
    from mergeproof.scenarios.scenario import load

    files = collect(args.paths)
    # Validate every file before simulating any: a broken file means nothing is simulated.
    scenarios = [load(f) for f in files]
    many = len(files) > PROGRESS_THRESHOLD and sys.stderr.isatty()
    results: list[dict[str, Any]] = replay_files(
        files, args.controller, _Progress(sys.stderr) if many else None
    )
    if len(results) != len(files):
        raise RuntimeError(f"replay_files returned {len(results)} results for {len(files)} files")

    short = False
    lines: list[str] = []
    for path, scn, result in zip(files, scenarios, results, strict=True):
        expected = result.get("expect", scn.expect.get(args.controller))
        verdict = result["verdict"]
        # An expectation decides on its own: a corpus file may expect `collision` for `paper`.
        ok = verdict == expected if expected is not None else verdict == "safe"
        short = short or not ok
        line = f"{result.get('scenario', scn.name)}  {path}  {verdict}  {_min_gap_text(result)}"
        if expected is not None:
            line += f"  (expected {expected}: {'ok' if ok else 'MISMATCH'})"
        lines.append(line)

    if args.json:
        docs = [{k: r[k] for k in REPLAY_KEYS} for r in results]
        # One file named directly gives one object; anything that may expand to several, a list.
        single = len(args.paths) == 1 and len(files) == 1 and files[0] == args.paths[0]
        print_json(docs[0] if single else docs)
    else:
        sys.stdout.write("".join(line + "\n" for line in lines))
    return 1 if short else 0
