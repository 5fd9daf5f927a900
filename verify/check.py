"""``mergeproof check``: the main job.

Prove ``reference``; hunt corner cases in ``paper`` and ``reference``; replay every
counterexample with both controllers and the regression corpus with all three in
SUMO; write ``reports/verification.md`` / ``.json`` and ``reports/corners-paper.md``.
Exit 0 only if everything about ``reference`` holds and the corpus meets its
expectations; ``paper``'s counterexamples are findings, not failures (SPEC §6).

``--controller C`` (a controller over the arithmetic interface) checks C instead: C
proved, C's corner cases (its own ``corners`` search, re-checked exactly, with braking-model
scripts) replayed with C and ``none``, its
vacuity witnesses with C, the corpus (``--corpus``) with C, ``reference`` and ``none``,
written to ``--out`` (default ``mergeproof-out/check/C``, never the committed
``reports/``).  No corner search of ``paper`` and no float/exact agreement (that
measures ``reference``'s ``plan()``): they are about this project's controllers.
"""

from __future__ import annotations

import json
import platform
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import TypeVar

from mergeproof.scenarios.atomic import write_atomic
from mergeproof.scenarios.errors import InputError
from mergeproof.scenarios.files import collect
from mergeproof.strategies.controllers import REFERENCE
from mergeproof.strategies.params import DEFAULT

from . import baseline, cache, report_md
from .agreement import measure
from .baseline import VERIFICATION_FORMAT
from .core.domain import Domain
from .corners import corners, report, write_scenarios
from .crosscheck import cross_checked, shortfalls
from .progress import stage
from .prove import prove

CORPUS = Path("scenarios/corpus")
OWN = REFERENCE.name  # the controller this project checks; ``--controller`` names another
AGREEMENT_STATES = 2_000  # benchmarks/prove.py runs 10^5
REPORTS = Path("reports")
T = TypeVar("T")


def _say(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def run(args) -> int:  # noqa: ANN001 - argparse namespace
    import libsumo
    import z3

    from .cli import OUT_ROOT

    # Bad input is found before any work: a range past the last shape, a baseline that
    # is not a report, a cache that cannot be a directory.
    from .core.domain import shapes
    from .narrow import shape_range

    spec = getattr(args, "controller", None) or OWN
    own = spec == OWN
    out = Path(getattr(args, "out", None) or (REPORTS if own else Path(OUT_ROOT) / "check" / spec))
    corpus_dir = corpus_folder(getattr(args, "corpus", None))
    sel = getattr(args, "shapes", None)
    todo, _, _ = shape_range(sel)  # a range past the last shape is bad input (exit 2)
    base_file = getattr(args, "baseline", None)
    old = baseline.load(base_file, spec) if base_file else None
    root = cache.open_dir(getattr(args, "cache", None), not getattr(args, "no_cache", False))
    seed = getattr(args, "seed", 0) or 0
    dom = Domain()
    timings: dict[str, float] = {}
    proofs = cache.Cache.for_code(root, "proof", (f"z3 {z3.get_version_string()}", platform.machine()),
                                  [spec])
    sims = cache.Cache.for_code(root, "replay", (f"sumo {_sumo_version(libsumo)}", platform.machine()),
                                [spec])

    keys = [s.key for s in todo]
    _say(f"[1/4] proving {spec} over the domain ({len(todo)} of {len(shapes())} shapes)")
    (proof, timings["prove_reference_s" if own else "prove_s"]), hit = proofs.get_or_compute(
        "check.prove", (spec, keys, dom, DEFAULT), _timed(lambda: prove(
            spec, dom, progress=stage("shapes"), shape_list=todo, cache=proofs)[0]))
    _cached(hit, "the proof")
    if sel:
        proof["domain"]["PARTIAL RUN"] = (f"only shapes {sel[0]}-{sel[1]} of {len(shapes())}: "
                                         + "; ".join(keys))
    cross_checked(args, proof, todo)  # the proof's cross_check key, read by _finish

    # reference's proof above already searched its every path for violations: its corner
    # cases are exactly the proof's (re-checked) counterexamples.  Another controller gets
    # the corner search itself, which also scripts braking-model cases for SUMO.
    hunted = "paper" if own else spec
    _say(f"[2/4] corner cases of {hunted}")

    def hunt() -> dict:
        t0 = time.perf_counter()
        f = corners(hunted, 3, seed, dom, progress=stage("shapes"), shape_list=todo, cache=proofs)
        return report(hunted, f, time.perf_counter() - t0, dom, DEFAULT)

    found: dict[str, dict] = {}
    (found[hunted], timings[f"corners_{hunted}_s" if own else "corners_s"]), hit = proofs.get_or_compute(
        "check.corners", (hunted, 3, seed, keys, dom, DEFAULT), _timed(hunt))
    _cached(hit, "the corner search")
    if own:
        found[spec] = proof_corners(proof)
    # Only this run's files are replayed: a file an earlier run left in the folder is not
    # about this run's search.
    corner_files = [str(p) for c in found for p in sorted(write_scenarios(found[c], out / "corners" / c))]
    witnesses = {**proof, "obligations": [e for e in proof["obligations"]
                                          if e["id"] == "vacuity" and e["counterexample"]]}
    wfiles = [str(p) for p in sorted(write_scenarios(witnesses, out / "witnesses" / spec))]

    _say("[3/4] replaying counterexamples and the corpus in SUMO")
    replays: dict[str, dict[str, list[dict]]] = {"corners": {}, "corpus": {}, "witnesses": {}}
    spent: list[float] = []
    if corner_files:
        # ``none`` too: a gap violation of reference's replay that no-control traffic also
        # has (IDM between vehicles reference left alone) is not reference's doing.
        for ctl in ("paper", "reference", "none") if own else (spec, "none"):
            replays["corners"][ctl] = replay_units(sims, corner_files, ctl, f"corners with {ctl}", spent)
    replays["witnesses"] = {spec: replay_units(sims, wfiles, spec, "witnesses", spent)}
    corpus = collect([str(corpus_dir)]) if corpus_dir.is_dir() and any(corpus_dir.glob("*.json")) else []
    for ctl in ("reference", "paper", "none") if own else (spec, "reference", "none"):
        replays["corpus"][ctl] = replay_units(sims, corpus, ctl, f"corpus with {ctl}", spent)
    # The replays' own times, each as first measured (cached ones too): the same inputs
    # give the same report, however much of it the cache held.
    timings["replay_s"] = round(sum(spent), 1)

    agree = None
    if own:
        _say("[4/4] float against exact decisions, writing reports")
        (agree, timings["agreement_s"]), hit = proofs.get_or_compute(
            "check.agreement", (AGREEMENT_STATES, seed),
            _timed(lambda: measure(AGREEMENT_STATES, seed).describe()))
        _cached(hit, "the float/exact agreement")
    else:
        _say(f"[4/4] writing reports to {out}")
    return _finish(proof, found, replays, timings, agree, sel, len(todo), len(shapes()), old, base_file,
                   spec, out)


def corpus_folder(given: str | None) -> Path:
    """``--corpus``: a directory (bad input otherwise, before any work); default
    ``scenarios/corpus`` if there is one."""
    if given is None:
        return CORPUS
    if not Path(given).is_dir():
        raise InputError(given, "--corpus", "must be a directory of scenario files")
    return Path(given)


def _finish(proof: dict, found: dict, replays: dict, timings: dict, agree: dict | None, sel: tuple | None,
            done: int, total: int, old: dict | None, base_file: str | None, spec: str = OWN,
            out: Path = REPORTS) -> int:
    result = assemble(proof, found, replays, timings, spec)
    result["agreement"] = agree
    if agree is not None and (agree["unsafe"] or agree["disagreement_rate"] > 0.001):
        result["verdict"]["shortfalls"].append(
            f"float and exact plan() disagree on {agree['disagree']} of {agree['in_domain']} states "
            f"({agree['unsafe']} in the unsafe direction)")
        result["verdict"]["ok"] = False
    disagree = shortfalls(proof["cross_check"]) if "cross_check" in proof else []
    result["verdict"]["shortfalls"] += disagree
    result["verdict"]["ok"] = result["verdict"]["ok"] and not disagree
    if sel:
        result["verdict"]["shortfalls"].insert(0, f"partial run: {done} of {total} shapes proved")
        result["verdict"]["ok"] = False
    write_atomic(out / "verification.json", json.dumps(result, indent=2) + "\n")
    write_atomic(out / "verification.md", report_md.verification(result))
    if "paper" in found:
        write_atomic(out / "corners-paper.md", report_md.corners_paper(result))
    ok = result["verdict"]["ok"]
    for line in result["verdict"]["shortfalls"]:
        print(f"SHORT: {line}")
    s = proof["summary"]
    paper = f"paper: {len(found['paper']['obligations'])} counterexamples; " if "paper" in found else ""
    print(f"{spec}: {s['proved']} proved, {s['counterexample']} counterexample, {s['unknown']} unknown; "
          f"{paper}corpus: {sum(len(v) for v in replays['corpus'].values())} replays; "
          f"{'OK' if ok else 'FALLS SHORT'} ({out / 'verification.md'})")
    if old is not None and base_file is not None:
        # The report written above is this run's; the gate compares it as written.
        changes = baseline.compare(old, json.loads(json.dumps(result)))
        for line in baseline.report(changes, base_file):
            print(line)
        if spec == OWN:  # SPEC §6: anything short for reference fails, baseline or not
            ok = ok and not any(c.fails for c in changes)
        else:
            # Another controller's gate is relative: its known flaws (the baseline's own
            # shortfalls) pass, anything lost or newly short fails.
            new = [x for x in result["verdict"]["shortfalls"] if x not in old["verdict"]["shortfalls"]]
            for x in new:
                print(f"NEW SHORTFALL: {x}")
            ok = not new and not any(c.fails for c in changes)
    return 0 if ok else 1


def _timed(compute: Callable[[], T]) -> Callable[[], tuple[T, float]]:
    """``compute`` with the seconds it took (rounded as the report shows them): a cached
    unit keeps the timing of the run that computed it."""
    def f() -> tuple[T, float]:
        t0 = time.perf_counter()
        value = compute()
        return value, round(time.perf_counter() - t0, 1)
    return f


def _cached(hit: bool, what: str) -> None:
    if hit:
        _say(f"  {what}: from the cache")


def replay_units(sims: cache.Cache, files: list[str], controller: str, what: str, spent: list[float]
                 ) -> list[dict]:
    """``replay_files`` with each (file content, controller) a cached unit: only the files
    whose bytes (or whose code, or SUMO) changed are simulated.  Appends each replay's
    seconds, as first measured, to ``spent``."""
    from mergeproof.scenarios.replay import replay_files

    keys = [sims.key("replay", (controller, Path(f).read_bytes())) for f in files]
    got: dict[int, tuple[dict, float]] = {}
    for i, k in enumerate(keys):
        hit, value = sims.load("replay", k)
        if hit:
            got[i] = value
    todo = [i for i in range(len(files)) if i not in got]
    if got:
        _say(f"  {what}: {len(got)} of {len(files)} from the cache")
    if todo:
        bar, last = stage(what), [time.perf_counter()]

        def each(n: int, total: int, path: str, res: dict) -> None:
            now = time.perf_counter()
            i = todo[n - 1]
            # The session's start and the validation of every file go to the first replay.
            got[i] = (res, round(now - last[0], 3))
            last[0] = now
            sims.store("replay", keys[i], got[i])
            bar(n, total)

        replay_files([files[i] for i in todo], controller, each)
    out = []
    for i, f in enumerate(files):
        res, seconds = got[i]
        spent.append(seconds)
        out.append({**res, "source": f})  # the same bytes may lie at another path
    return out


def proof_corners(proof: dict) -> dict:
    entries = [e for e in proof["obligations"] if e["status"] == "counterexample" and e["id"] != "vacuity"]
    return {**proof, "obligations": entries,
            "summary": {"proved": 0, "counterexample": len(entries), "unknown": 0, "seconds": 0.0}}


def _strip(r: dict) -> dict:
    return {k: v for k, v in r.items() if k not in ("expect",)}


def assemble(proof: dict, found: dict, replays: dict, timings: dict, spec: str = OWN) -> dict:
    """The report's object.  Its verdict keys ``reference_*`` are named for the project's
    own controller; checking another one they lose the prefix (``no_merge_on_corner_states``)."""
    import libsumo

    short: list[str] = []
    pre = "reference_" if spec == OWN else ""
    genuine_witnesses(proof, replays["witnesses"][spec])
    s = proof["summary"]
    short += [f"lemma {e['id']} ({e['detail']}): {e['status']}" for e in proof.get("lemmas", [])
              if e["status"] != "proved"]
    if s["counterexample"] or s["unknown"]:
        short.append(f"{spec} proof: {s['counterexample']} counterexample, {s['unknown']} unknown")
    if found[spec]["obligations"]:
        short.append(f"{spec} corners: {len(found[spec]['obligations'])} counterexamples")
    # On generated states (paper's corners, the vacuity witnesses) reference must be safe;
    # R may still be waiting at the horizon (no_merge: it fell back, or its planned merge
    # lies later) — not unsafe, but counted and reported.
    generated = replays["corners"].get(spec, []) + replays["witnesses"][spec]
    waiting = [r for r in generated if r["verdict"] == "no_merge"]
    baseline = {r["source"]: r for r in replays["corners"].get("none", [])}
    as_none = [r for r in generated if r["verdict"] in ("gap_violation", "collision")
               and also_without_control(r, baseline.get(r["source"]))]
    for r in generated:
        if r["verdict"] != "safe" and r not in waiting and r not in as_none:
            short.append(f"{spec} replay of {r['source']}: {r['verdict']}")
    for ctl, rs in replays["corpus"].items():
        for r in rs:
            exp = r.get("expect")
            if exp is not None and r["verdict"] != exp:
                short.append(f"corpus {r['source']} with {ctl}: {r['verdict']}, expected {exp}")
            if ctl == spec and r["verdict"] != "safe" and exp is None:
                short.append(f"corpus {r['source']} with {spec}: {r['verdict']}")
    decisions = [d for v in replays.values() for rs in v.values() for r in rs for d in r.get("decisions", [])]
    outside = sum(1 for d in decisions if not d["in_domain"])
    return {
        "format": VERIFICATION_FORMAT,
        "controller": spec,
        "versions": {"z3": proof["z3"], "sumo": _sumo_version(libsumo), "python": platform.python_version()},
        "domain": proof["domain"],
        "proof": proof,
        "corners": found,
        "replays": {k: {c: [_strip(r) | {"expect": r.get("expect")} for r in rs] for c, rs in v.items()}
                    for k, v in replays.items()},
        "timings": timings,
        "verdict": {"ok": not short, "shortfalls": short,
                    f"{pre}no_merge_on_corner_states": sum(
                        1 for r in replays["corners"].get(spec, []) if r["verdict"] == "no_merge"),
                    "corner_states": len(replays["corners"].get(spec, [])),
                    f"{pre}violations_none_has_too": [r["source"] for r in as_none],
                    # SPEC §3 scope: every decision a replay hands the controller, in the domain?
                    "decisions": len(decisions), "decisions_outside_domain": outside},
    }


def also_without_control(r: dict, none: dict | None) -> bool:
    """Every pair below S_safe in reference's replay is below S_safe without control too,
    and every pair that collides collides without control too (traffic reference left
    alone: a scripted braking leader in front of a tight IDM chain, SPEC §7)."""
    if none is None:
        return False
    hits = {(c["collider"], c["victim"]) for c in none["collisions"]}
    if not all((c["collider"], c["victim"]) in hits for c in r["collisions"]):
        return False
    pairs = {(g["leader"], g["follower"]) for g in none["gap_violations"]}
    return all((g["leader"], g["follower"]) in pairs for g in r["gap_violations"])


def genuine_witnesses(proof: dict, replays: list[dict]) -> None:
    """A vacuity witness counts only if its SUMO replay takes its case in the first
    decision; otherwise that case's vacuity is ``unknown`` (the summary follows)."""
    first = {r["scenario"]: (r.get("decisions") or [{"path": []}])[0]["path"] for r in replays}
    for e in proof["obligations"]:
        w = e.get("counterexample")
        if e["id"] != "vacuity" or e["status"] != "proved" or w is None or w["name"] not in first:
            continue
        if e["path"][0] not in first[w["name"]]:
            e["status"] = "unknown"
            e["note"] = (f"the witness's replay in SUMO decides {first[w['name']]}, "
                         f"not a path through {e['path'][0]}")
    for k in ("proved", "counterexample", "unknown"):
        proof["summary"][k] = sum(1 for e in proof["obligations"] if e["status"] == k)


def _sumo_version(libsumo) -> str:  # noqa: ANN001
    return libsumo.getVersion()[1].removeprefix("SUMO ").strip()
