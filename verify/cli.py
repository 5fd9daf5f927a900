"""The ``mergeproof`` command line (SPEC §6): argument parsing and dispatch only.

Each verb imports its implementation inside its handler, so ``mergeproof replay``
never pays for z3 and ``mergeproof prove`` never loads libsumo.
Exit codes: 0 all held, 1 something falls short, 2 bad input or usage.
"""

from __future__ import annotations

import argparse
import importlib
import json
import os
import sys
from collections.abc import Callable, Sequence
from typing import Any, TextIO

from mergeproof.scenarios.errors import InputError
from mergeproof.strategies.cases import CASE_IDS
from mergeproof.strategies.controllers import CONTROLLERS as PLANNERS

from .core.obligations import OBLIGATIONS

# `none` is SUMO's IDM + LC2013: it has no plan to prove or falsify.
PLANNING_CONTROLLERS = PLANNERS
CONTROLLERS = (*PLANNERS, "none")
CASES = CASE_IDS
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


def print_json(obj: object, out: TextIO | None = None) -> None:
    """Deterministic machine output: 2-space indent, trailing newline."""
    (out or sys.stdout).write(json.dumps(obj, indent=2) + "\n")


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a positive integer, not {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be a positive integer, not {value}")
    return value


def _seed(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a non-negative integer, not {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be a non-negative integer, not {value}")
    return value


class _NotImplementedYet(Exception):
    pass


def _lookup(module: str, func: str = "run") -> Callable[..., Any]:
    try:
        mod = importlib.import_module(module)
    except ModuleNotFoundError as exc:
        # Only the verb's own module missing means "not written yet"; a missing
        # dependency inside it is a real error and must surface.
        if exc.name != module:
            raise
        raise _NotImplementedYet from None
    return getattr(mod, func)


def _dispatch(module: str) -> Callable[[argparse.Namespace], int]:
    def handler(args: argparse.Namespace) -> int:
        return int(_lookup(module)(args))

    return handler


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


def _replay(args: argparse.Namespace) -> int:
    from mergeproof.scenarios.files import collect
    from mergeproof.scenarios.scenario import load

    files = collect(args.paths)
    # Validate every file before simulating any: a broken file means nothing is simulated.
    scenarios = [load(f) for f in files]
    replay_files = _lookup("mergeproof.scenarios.replay", "replay_files")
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


def _controller_type(choices: tuple[str, ...]) -> Callable[[str], str]:
    """``--controller``: an id of ``choices`` or ``package.module:attr`` naming a
    ``strategies.interface.Controller``, resolved while parsing: a bad one is one line
    (``InputError``'s form, naming the option and the rule) and exit 2, before any work.
    As ``python -m`` does, the current directory is searched first for the module, so
    ``--controller examples.gap_merger:CONTROLLER`` works from a checkout's root."""
    from mergeproof.strategies.controllers import ControllerError, resolve
    from mergeproof.strategies.interface import IMPORT_PATH

    def parse(text: str) -> str:
        if text in choices:
            return text
        rule = f"must be one of {', '.join(choices)} or package.module:attr"
        if IMPORT_PATH.fullmatch(text):
            if "" not in sys.path and os.getcwd() not in sys.path:
                sys.path.insert(0, os.getcwd())
            try:
                resolve(text)
                return text
            except ControllerError as exc:
                rule = exc.rule
        # argparse would add its usage lines; bad input is one line (SPEC §6, exit 2).
        print(f"mergeproof: error: {InputError('--controller', repr(text), rule)}", file=sys.stderr)
        raise SystemExit(2)

    return parse


def _add_controller(p: argparse.ArgumentParser, choices: tuple[str, ...] = CONTROLLERS) -> None:
    p.add_argument(
        "--controller", type=_controller_type(choices), default="reference", metavar="C",
        help=f"controller: {', '.join(choices)} or package.module:attr (default: reference)",
    )


def _add_json(p: argparse.ArgumentParser) -> None:
    p.add_argument("--json", action="store_true", help="print the machine-readable form")


def _shapes(text: str) -> tuple[int, int]:
    a, _, b = text.partition("-")
    try:
        lo, hi = int(a), int(b or a)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--shapes takes A-B (whole numbers), not {text!r}") from None
    if not 0 <= lo <= hi:
        raise argparse.ArgumentTypeError(f"--shapes: need 0 <= A <= B, not {text!r}")
    return lo, hi


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="mergeproof",
        description="Prove, falsify and replay a preemptive cooperative on-ramp merging strategy.",
        epilog="Exit codes: 0 all held, 1 something falls short, 2 bad input or usage.",
    )
    verbs = parser.add_subparsers(dest="verb", metavar="VERB", required=True)

    p = verbs.add_parser(
        "check",
        help="the main job: prove, hunt corner cases, replay them and the corpus, write reports",
        description="Prove `reference`, hunt corner cases in `paper` and `reference`, replay them and "
        "the regression corpus in SUMO, write reports/verification.md and .json.",
    )
    _add_json(p)
    p.add_argument("--seed", type=_seed, default=0, help="seed for every random choice (default: 0)")
    p.add_argument("--shapes", type=_shapes, default=None, metavar="A-B",
                   help="only neighbourhood shapes A..B of verify.core.domain.shapes() (a partial run, "
                        "labelled as such in every report); default: all")
    p.set_defaults(handler=_dispatch("mergeproof.verify.check"))

    p = verbs.add_parser(
        "prove", help="discharge proof obligations", description="Discharge proof obligations (SPEC §3)."
    )
    _add_controller(p, PLANNING_CONTROLLERS)
    p.add_argument("--case", choices=CASES, metavar="ID", help="only obligations of paths through this case")
    p.add_argument("--obligation", choices=OBLIGATIONS, metavar="ID", help="only this obligation")
    _add_json(p)
    p.set_defaults(handler=_dispatch("mergeproof.verify.prove"))

    p = verbs.add_parser(
        "corners",
        help="find diverse counterexamples, write each as a scenario file",
        description="Find diverse counterexamples and write each as a scenario file.",
    )
    _add_controller(p, PLANNING_CONTROLLERS)
    p.add_argument("--out", metavar="DIR", help="directory for the scenario files")
    p.add_argument("--max", type=_positive_int, metavar="N", help="at most N counterexamples")
    p.add_argument("--seed", type=_seed, default=0, help="seed (default: 0)")
    _add_json(p)
    p.set_defaults(handler=_dispatch("mergeproof.verify.corners"))

    p = verbs.add_parser(
        "replay",
        help="replay scenario files in SUMO",
        description="Replay scenario files in SUMO (directories: every *.json inside, recursively).",
    )
    p.add_argument("paths", nargs="+", metavar="FILE_OR_DIR", help="scenario file or directory")
    _add_controller(p)
    _add_json(p)
    p.set_defaults(handler=_replay)

    p = verbs.add_parser(
        "fuzz",
        help="property-based search for unsafe states",
        description="Property-based search (Hypothesis) for unsafe states, shrunk, written as scenarios.",
    )
    _add_controller(p, PLANNING_CONTROLLERS)
    p.add_argument("--examples", type=_positive_int, metavar="N", help="number of examples to try")
    p.add_argument("--seed", type=_seed, default=0, help="seed (default: 0)")
    _add_json(p)
    p.set_defaults(handler=_dispatch("mergeproof.verify.fuzz"))

    p = verbs.add_parser(
        "reproduce",
        help="the paper's experiment: 9 flow combinations, no control vs preemptive",
        description="The paper's experiment (section 4): 9 flow combinations, no control vs preemptive.",
    )
    p.add_argument("--quick", action="store_true", help="a short run for a smoke test")
    p.add_argument("--seeds", type=_positive_int, metavar="K", help="number of random seeds per combination")
    # Checked by the verb (scenarios.reproduce.truck_share): one line naming the option and its rule.
    p.add_argument("--truck-share", metavar="F", default=None,
                   help="share of trucks (CAT) in the demand, in [0, 0.5] (default 0.2)")
    _add_json(p)
    p.set_defaults(handler=_dispatch("mergeproof.scenarios.reproduce"))
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:
        # argparse exits 0 for --help and 2 for usage errors; return the code instead.
        return exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 2)
    try:
        return args.handler(args)
    except InputError as exc:
        print(f"mergeproof: error: {exc}", file=sys.stderr)
        return 2
    except _NotImplementedYet:
        print(f"mergeproof: {args.verb}: not implemented yet", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("mergeproof: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
