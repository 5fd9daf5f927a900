"""``mergeproof replay``: replay scenario files in SUMO and print, per file, its verdict,
path, first collision and gap violation, why it did not merge or diverged and whether
its ``expect`` was met (``--explain``: every decision and shield intervention), then a
summary line; ``--json`` prints the SPEC §5 objects instead.  ``--export DIR`` and
``--plot OUT.png`` replay each file once more, recording every step, and write it as a
SUMO configuration (``scenarios.replay_export``) or a diagram (``scenarios.replay_plot``).

libsumo is imported inside ``run``, so that loading the CLI never pays for it.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from collections.abc import Callable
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

    from .campaign import from_args

    # The --json shape follows the argument list alone, however a path is spelt: exactly
    # one argument that is a file gives one object; a directory or several arguments, a list.
    single = len(args.paths) == 1 and os.path.isfile(args.paths[0])
    files = collect(args.paths)
    # Validate every file before simulating any: a broken file means nothing is simulated.
    scenarios = [load(f) for f in files]
    views = _views(args, scenarios)
    many = len(files) > PROGRESS_THRESHOLD
    with from_args(args, "replay") as pool:
        results: list[dict[str, Any]] = replay_files(
            files, args.controller, _Progress(sys.stderr) if many else None, pool
        )
    if len(results) != len(files):
        raise RuntimeError(f"replay_files returned {len(results)} results for {len(files)} files")

    short = False
    lines: list[str] = []
    tally: list[tuple[str, str | None, bool]] = []
    for path, scn, result in zip(files, scenarios, results, strict=True):
        expected = result.get("expect", scn.expect.get(args.controller))
        verdict = result["verdict"]
        # An expectation decides on its own: a corpus file may expect `collision` for `paper`.
        ok = verdict == expected if expected is not None else verdict == "safe"
        short = short or not ok
        tally.append((verdict, expected, ok))
        line = f"{result.get('scenario', scn.name)}  {path}  {verdict}  {_min_gap_text(result)}"
        if expected is not None:
            line += f"  (expected {expected}: {'ok' if ok else 'MISMATCH'})"
        lines.append(line)
        lines += [f"    {d}" for d in details(result, scn.horizon, getattr(args, "explain", False))]
    lines.append(summary(tally))

    if args.json:
        docs = [{k: r[k] for k in REPLAY_KEYS} for r in results]
        print_json(docs[0] if single else docs)
    else:
        sys.stdout.write("".join(line + "\n" for line in lines))
    if views is not None:
        views(results, sys.stderr if args.json else sys.stdout)
    return 1 if short else 0


Views = Callable[[list[dict[str, Any]], TextIO], None]


def _views(args: argparse.Namespace, scenarios: list[Any]) -> Views | None:
    """``--export`` / ``--plot``: every target checked now, before anything is simulated;
    the returned step replays each file once more with a recorder and writes its views."""
    export_dir, plot_out = getattr(args, "export", None), getattr(args, "plot", None)
    if export_dir is None and plot_out is None:
        return None
    from mergeproof.scenarios.replay_export import check_export_dir
    from mergeproof.scenarios.replay_plot import check_plot_out

    stems = check_export_dir(export_dir, scenarios) if export_dir is not None else {}
    pngs = check_plot_out(plot_out, scenarios) if plot_out is not None else []

    def write(results: list[dict[str, Any]], out: TextIO) -> None:
        from mergeproof.scenarios.replay import Replayer
        from mergeproof.scenarios.replay_export import export, record
        from mergeproof.scenarios.replay_plot import plot

        with Replayer() as rp:
            for i, (scn, first) in enumerate(zip(scenarios, results, strict=True)):
                rec = record(scn, args.controller, rp)
                if any(rec.result[k] != first[k] for k in REPLAY_KEYS):
                    raise RuntimeError(f"{scn.source}: the recorded replay differs from the first one")
                if export_dir is not None:
                    export(rec, export_dir, stems[scn.source])
                    cfg = os.path.join(export_dir, stems[scn.source] + ".sumocfg")
                    out.write(f"exported {scn.source} to {cfg}\n")
                if plot_out is not None:
                    plot(rec, pngs[i])
                    out.write(f"plotted {scn.source} to {pngs[i]}\n")

    return write


def _t(t: float | None) -> str:
    return "t = ?" if t is None else f"t = {t:.2f} s"


def _place(p: dict[str, Any] | None) -> str:
    if not p or p.get("lane") is None:
        return "place not recorded"
    x = p.get("x")
    return f"{p['lane']} lane" + ("" if x is None else f" at x = {x:.1f} m")


def details(result: dict[str, Any], horizon: float, explain: bool = False) -> list[str]:
    """The lines under a file's verdict line: its path, its first collision and gap
    violation (who, when, where), why it did not merge or diverged; with ``explain``
    every decision (time, vehicle, path or reason) and every shield intervention."""
    ex = result.get("explain") or {}
    out = [f"path: {' → '.join(result.get('path', [])) or '(no decision)'}"]
    coll, viol = result.get("collisions", []), result.get("gap_violations", [])
    if coll:
        c, places = coll[0], ex.get("collisions", [])
        out.append(f"first collision: {c['collider']} into {c['victim']} at {_t(c['time'])}, "
                   f"{_place(places[0] if places else None)}")
    if viol:
        v, places = viol[0], ex.get("gap_violations", [])
        out.append(f"first gap violation: {v['follower']} behind {v['leader']} from {_t(v['time'])}, "
                   f"{_place(places[0] if places else None)}; "
                   f"least gap {v['gap']:.2f} m at {_t(v['min_time'])}")
    verdict = result.get("verdict")
    if verdict == "no_merge":
        out.append(f"no merge: {_no_merge(result, ex, horizon)}")
    elif verdict == "diverged":
        out.append(f"diverged: {_diverged(result, ex)}")
    if explain:
        out += _trace(result, ex)
    return out


def _no_merge(result: dict[str, Any], ex: dict[str, Any], horizon: float) -> str:
    decisions, told = result.get("decisions", []), ex.get("decisions", [])
    target = ex.get("target") or {}
    if not decisions:
        why = "no controller decides (SUMO's own lane changing did not merge it)"
    else:
        last, said = decisions[-1], (told[-1] if len(told) == len(decisions) else {})
        handed = [e for e in result.get("shield", []) if e.get("reason") != "hold"]
        if all(d["path"] == ["fallback"] for d in decisions):
            why = f"every decision was fallback ({len(decisions)}, the last at {_t(last['t'])})"
        elif said.get("note"):
            why = f"the last decision ({_t(last['t'])}) has no plan: {said['note']}"
        elif said.get("feasible") is False:
            why = f"the last decision ({_t(last['t'])}) is not feasible"
        elif last["path"] == ["fallback"]:
            why = f"the last decision ({_t(last['t'])}) was fallback"
        elif said.get("merge_time") is not None and said["merge_time"] > horizon:
            why = f"the last plan merges at {_t(said['merge_time'])}, after the horizon ({horizon:g} s)"
        elif handed:
            why = f"the runtime shield handed the plan back ({handed[-1]['reason']} at {_t(handed[-1]['t'])})"
        else:
            why = f"the last plan ({' → '.join(last['path'])}, {_t(last['t'])}) did not bring it in"
    if target.get("lane") is None:
        return f"{why}; it left the network without entering the outer lane"
    return f"{why}; at the horizon it is in the {target['lane']} lane at x = {target['x']:.1f} m, " \
           f"v = {target['v']:.2f} m/s"


def _diverged(result: dict[str, Any], ex: dict[str, Any]) -> str:
    from mergeproof.scenarios.replay_result import DIVERGENCE_LIMIT

    parts = []
    div = ex.get("divergence")
    if div and div["value"] > DIVERGENCE_LIMIT:
        parts.append(f"{div['vehicle']} is {div['value']:.3f} m off its plan at {_t(div['time'])} "
                     f"(limit {DIVERGENCE_LIMIT} m)")
    elif not ex:
        parts.append(f"plan divergence {result.get('plan_divergence_m')} m (limit {DIVERGENCE_LIMIT} m)")
    parts += [f"{f['vehicle']}'s planned lane change was not carried out ({_t(f['time'])})"
              for f in ex.get("lane_failures", [])]
    return "; ".join(parts) or "SUMO did not execute the plan"


def _trace(result: dict[str, Any], ex: dict[str, Any]) -> list[str]:
    from mergeproof.scenarios.replay_shield import REASONS

    meaning = dict(zip(REASONS, (
        "a planned command broke Safe_rho: braking, plan handed back",
        "a pair left the invariant: braking, plan handed back",
        "a lane change due now would break Safe_rho: not made, plan handed back",
        "released outside the invariant: held, braking"), strict=True))
    decisions, told = result.get("decisions", []), ex.get("decisions", [])
    out = [f"decisions ({len(decisions)}):"]
    for i, d in enumerate(decisions):
        said = told[i] if len(told) == len(decisions) else {}
        path = " → ".join(d["path"]) or "(no path)"
        if said.get("note"):
            why = f"no plan: {said['note']}"
        elif d["path"] == ["fallback"]:
            why = "no adoptable plan: R waits, asked again"
        else:
            why = ", ".join(
                ([f"cooperative vehicle {said['coop']}"] if said.get("coop") else [])
                + ([f"merge at {_t(said['merge_time'])}"] if said.get("merge_time") is not None else []))
        domain = "" if d.get("in_domain", True) else "  [state outside the proofs' domain]"
        out.append(f"  {_t(d['t'])}  {d['vehicle']}  {path}" + (f"  ({why})" if why else "") + domain)
    shield = result.get("shield", [])
    if shield:
        out.append(f"shield ({len(shield)}):")
        out += [f"  {_t(e['t'])}  {e['vehicle']}  {e['reason']}: {meaning.get(e['reason'], '?')}"
                for e in shield]
    return out


def summary(tally: list[tuple[str, str | None, bool]]) -> str:
    """The last line: files, verdict counts, expectations met and missed, files falling short."""
    from mergeproof.scenarios.scenario import VERDICTS

    counts = [f"{sum(1 for v, _, _ in tally if v == name)} {name}" for name in VERDICTS
              if any(v == name for v, _, _ in tally)]
    with_expect = [ok for _, e, ok in tally if e is not None]
    missed = len(with_expect) - sum(with_expect)
    short = sum(1 for _, _, ok in tally if not ok)
    return (f"summary: {len(tally)} file{'s' if len(tally) != 1 else ''}: {', '.join(counts)}; "
            f"expect met {sum(with_expect)} of {len(with_expect)}, "
            f"{missed} mismatch{'es' if missed != 1 else ''}; "
            f"{short} falling short")
