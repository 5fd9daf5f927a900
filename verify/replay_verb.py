"""``mergeproof replay``: replay scenario files in SUMO and print one line (or the SPEC §5
object) per file.

libsumo is imported inside ``run``, so that loading the CLI never pays for it.
"""

from __future__ import annotations

import argparse
import json
import os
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
    """Progress of a long replay on stderr: a one-line bar for a person at a terminal, one
    plain line per file for a log (a ``\r`` bar is unreadable there)."""

    def __init__(self, stream: TextIO, width: int = 30) -> None:
        self.stream = stream
        self.width = width
        self.tty = stream.isatty()

    def __call__(self, done: int, total: int, path: str = "", result: dict[str, Any] | None = None) -> None:
        if self.tty:
            filled = self.width * done // max(total, 1)
            self.stream.write(f"\r[{'#' * filled}{'.' * (self.width - filled)}] {done}/{total}")
            if done >= total:
                self.stream.write("\n")
        else:
            res = result or {}
            name = str(res.get("scenario") or path)
            # A scenario name is free text: a newline in it must not break the log's lines.
            shown = name if name.isprintable() else json.dumps(name)
            self.stream.write(f"replay {done}/{total} {shown} {res.get('verdict', '?')}\n")
        self.stream.flush()


def _min_gap_text(result: dict[str, Any]) -> str:
    gap = result.get("min_gap")
    value = gap.get("value") if isinstance(gap, dict) else None
    return "min_gap=n/a" if value is None else f"min_gap={value:.2f}m"


def run(args: argparse.Namespace) -> int:
    from mergeproof.scenarios.files import collect
    from mergeproof.scenarios.replay import replay_files
    from mergeproof.scenarios.scenario import load

    # The --json shape follows the argument list alone, however a path is spelt: exactly
    # one argument that is a file gives one object; a directory or several arguments, a list.
    single = len(args.paths) == 1 and os.path.isfile(args.paths[0])
    files = collect(args.paths)
    # Validate every file before simulating any: a broken file means nothing is simulated.
    scenarios = [load(f) for f in files]
    many = len(files) > PROGRESS_THRESHOLD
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
        print_json(docs[0] if single else docs)
    else:
        sys.stdout.write("".join(line + "\n" for line in lines))
    return 1 if short else 0
