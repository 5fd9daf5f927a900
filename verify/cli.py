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
from mergeproof.scenarios.files import OUT_ROOT as FILES_OUT_ROOT
from mergeproof.strategies.cases import CASE_IDS
from mergeproof.strategies.controllers import CONTROLLERS as PLANNERS

from mergeproof import __version__

from .core.obligations import OBLIGATIONS

# `none` is SUMO's IDM + LC2013: it has no plan to prove or falsify.
PLANNING_CONTROLLERS = PLANNERS
CONTROLLERS = (*PLANNERS, "none")
CASES = CASE_IDS
#: Where ``corners`` and ``fuzz`` write by default: not ``reports/``, whose committed files
#: only ``check`` regenerates.
OUT_ROOT = str(FILES_OUT_ROOT)
MAX_PER_KEY = 3  # corners: counterexamples per (obligation, path, traffic model)
FUZZ_EXAMPLES = 300  # fuzz: Hypothesis examples per round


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


def _ids(ids: Sequence[str]) -> str:
    return ", ".join(ids)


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
        help=f"controller: {_ids(choices)} or package.module:attr (default: reference)",
    )


def _add_workers(p: argparse.ArgumentParser, verb: str) -> None:
    from mergeproof.scenarios.campaign import DEFAULT_WORKERS

    p.add_argument("--workers", type=_positive_int, metavar="N", default=None,
                   help="worker processes, each with its own libsumo / z3 "
                        f"(default: {DEFAULT_WORKERS[verb]}); results are the same bytes for any N")
    p.add_argument("--scheduler", metavar="ADDRESS", default=None,
                   help="run the work units on the Dask cluster of this scheduler (e.g. tcp://host:8786) "
                        "instead of local processes")


def _add_cross_check(p: argparse.ArgumentParser) -> None:
    p.add_argument("--cross-check", action="store_true",
                   help="re-check every proved query with cvc5 from z3's SMT-LIB (key `cross_check` of the "
                        "report); a disagreement is a shortfall (exit 1)")


def _add_shapes(p: argparse.ArgumentParser, what: str) -> None:
    p.add_argument("--shapes", type=_shapes, default=None, metavar="A-B",
                   help=f"only neighbourhood shapes A..B (0-based, inclusive) of verify.core.domain.shapes() "
                        f"(a partial run, labelled as such in {what}); default: all")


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
    parser.add_argument("--version", action="version", version=f"mergeproof {__version__}")
    verbs = parser.add_subparsers(dest="verb", metavar="VERB", required=True)

    p = verbs.add_parser(
        "check",
        help="the main job: prove, hunt corner cases, replay them and the corpus, write reports",
        description="Prove `reference`, hunt corner cases in `paper` and `reference`, replay them and "
        "the regression corpus in SUMO, write reports/verification.md and .json. With --controller: the "
        "same for that controller (its proof's counterexamples, no search of `paper`).",
    )
    _add_json(p)
    _add_controller(p, PLANNING_CONTROLLERS)
    p.add_argument("--out", metavar="DIR",
                   help="directory of the reports (default: reports/ for reference, "
                        f"{OUT_ROOT}/check/CONTROLLER for any other)")
    p.add_argument("--corpus", metavar="DIR",
                   help="the regression corpus replayed (default: scenarios/corpus)")
    p.add_argument("--seed", type=_seed, default=0, help="seed for every random choice (default: 0)")
    _add_shapes(p, "every report")
    p.add_argument("--baseline", metavar="OLD.json",
                   help="a previous reports/verification.json: exit 1 if an obligation proved there is no "
                        "longer proved or a corpus verdict changed; every change is printed")
    p.add_argument("--cache", metavar="DIR",
                   help="the cache of results by content (default: ./.mergeproof-cache)")
    p.add_argument("--no-cache", action="store_true", help="compute everything, read and write no cache")
    _add_cross_check(p)
    p.set_defaults(handler=_dispatch("mergeproof.verify.check"))

    p = verbs.add_parser(
        "prove", help="discharge proof obligations", description="Discharge proof obligations (SPEC §3)."
    )
    _add_controller(p, PLANNING_CONTROLLERS)
    p.add_argument("--case", choices=CASES, metavar="ID",
                   help=f"only the shapes and paths through this case: {_ids(CASES)} (default: every case)")
    p.add_argument("--obligation", choices=OBLIGATIONS, metavar="ID",
                   help=f"only this obligation: {_ids(OBLIGATIONS)} (default: every obligation)")
    _add_shapes(p, "its report")
    _add_json(p)
    _add_cross_check(p)
    p.set_defaults(handler=_dispatch("mergeproof.verify.prove"))

    p = verbs.add_parser(
        "corners",
        help="find diverse counterexamples, write each as a scenario file",
        description="Find diverse counterexamples and write each as a scenario file.",
    )
    _add_controller(p, PLANNING_CONTROLLERS)
    p.add_argument("--out", metavar="DIR",
                   help=f"directory for the scenario files (default: {OUT_ROOT}/corners/CONTROLLER)")
    p.add_argument("--max", type=_positive_int, metavar="N", default=MAX_PER_KEY,
                   help=f"at most N counterexamples per (obligation, path, traffic model) "
                        f"(default: {MAX_PER_KEY})")
    p.add_argument("--seed", type=_seed, default=0, help="seed (default: 0)")
    _add_shapes(p, "its output")
    _add_json(p)
    _add_workers(p, "corners")
    p.set_defaults(handler=_dispatch("mergeproof.verify.corners"))

    p = verbs.add_parser(
        "replay",
        help="replay scenario files in SUMO",
        description="Replay scenario files in SUMO (directories: every *.json inside, recursively).",
    )
    p.add_argument("paths", nargs="+", metavar="FILE_OR_DIR", help="scenario file or directory")
    _add_controller(p)
    _add_json(p)
    p.add_argument("--explain", action="store_true",
                   help="also print every decision (time, vehicle, path or reason) and shield intervention")
    p.add_argument("--export", metavar="DIR",
                   help="also write each scenario as a SUMO configuration sumo-gui opens: DIR/NAME.sumocfg "
                        "(NAME: the scenario's name), its network, vehicle types, the recorded run, the "
                        "plans and DIR/README.txt on what it reproduces")
    p.add_argument("--plot", metavar="OUT.png",
                   help="also draw the time-position-speed diagram; with several scenarios one PNG each, "
                        "OUT-NAME.png")
    _add_workers(p, "replay")
    p.set_defaults(handler=_dispatch("mergeproof.verify.replay_verb"))

    p = verbs.add_parser(
        "fuzz",
        help="property-based search for unsafe states",
        description="Property-based search (Hypothesis) for unsafe states, shrunk, written as scenarios.",
    )
    _add_controller(p, PLANNING_CONTROLLERS)
    p.add_argument("--examples", type=_positive_int, metavar="N", default=FUZZ_EXAMPLES,
                   help=f"examples to try in each search round (default: {FUZZ_EXAMPLES})")
    p.add_argument("--seed", type=_seed, default=0, help="seed (default: 0)")
    p.add_argument("--out", metavar="DIR",
                   help=f"directory for the scenario files (default: {OUT_ROOT}/fuzz/CONTROLLER)")
    _add_json(p)
    _add_workers(p, "fuzz")
    p.set_defaults(handler=_dispatch("mergeproof.verify.fuzz"))

    p = verbs.add_parser(
        "reproduce",
        help="the paper's experiment: 9 flow combinations, no control vs preemptive",
        description="The paper's experiment (section 4): 9 flow combinations, no control vs preemptive.",
    )
    p.add_argument("--quick", action="store_true", help="a short run for a smoke test")
    p.add_argument("--seeds", type=_positive_int, metavar="K",
                   help="number of random seeds per combination (default: 3, 1 with --quick)")
    # Checked by the verb (scenarios.reproduce.truck_share): one line naming the option and its rule.
    p.add_argument("--truck-share", metavar="F", default=None,
                   help="share of trucks (CAT) in the demand, in [0, 0.5] (default: 0.2)")
    _add_controller(p, PLANNING_CONTROLLERS)
    _add_json(p)
    _add_workers(p, "reproduce")
    p.set_defaults(handler=_dispatch("mergeproof.scenarios.reproduce"))
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:
        # argparse exits 0 for --help and 2 for usage errors; return the code instead.
        return exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 2)
    if getattr(sys.stdout, "errors", None) == "strict" and hasattr(sys.stdout, "reconfigure"):
        # A file name that is not valid UTF-8 reaches us as lone surrogates: print its own
        # bytes rather than fail after the work is done and lose its results.
        sys.stdout.reconfigure(errors="surrogateescape")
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
        sys.stdout.flush()
        sys.stderr.flush()
        # Not a return: after its workers were terminated, the exit-time join of a process
        # pool's manager thread (concurrent.futures, Python 3.11) can block for good, and
        # nothing needs cleaning up (every output file is written atomically).
        os._exit(130)


if __name__ == "__main__":
    sys.exit(main())
