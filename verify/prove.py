"""``mergeproof prove``: discharge every obligation on every case path (mergeproof.proof/1)."""

from __future__ import annotations

import multiprocessing as mp
import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from fractions import Fraction

import z3
from mergeproof.scenarios.campaign import exit_with_parent
from mergeproof.scenarios.errors import InputError
from mergeproof.strategies.cases import CASE_IDS
from mergeproof.strategies.controllers import Controller, as_controller, decide_or_fallback
from mergeproof.strategies.params import DEFAULT, Params

from .cache import Cache
from .core import pair, recheck
from .core.domain import Domain, Shape, for_controller
from .core.engine import (
    Finding,
    Solver,
    candidates,
    defined,
    discharge,
    explore_shape,
    fresh_context,
    in_domain,
    state_names,
)
from .core.obligations import TRAFFIC
from .core.reach import prove_reach
from .core.shield import prove_shield
from .core.symbolic import PathResult
from .counterexample import scenario, size
from .narrow import reachable, select

RANK = {"proved": 0, "unknown": 1, "counterexample": 2}


@dataclass
class ShapeResult:
    shape: Shape
    findings: list[Finding]
    paths: int
    errors: list[str]
    witnesses: dict[str, dict[str, Fraction]] = field(default_factory=dict)  # case id -> state
    seconds: float = 0.0


Job = tuple[str, Shape, Domain, Params, frozenset[str] | None, int, str | None]


def prove_shape(job: Job) -> ShapeResult:
    """One shape's findings; with a case (the job's last item) only its paths through it
    are discharged (a path that failed to explore is always reported)."""
    controller, shape, dom, P, only, timeout_ms, case = job
    fresh_context()
    t0 = time.perf_counter()
    solver, paths = explore_shape(controller, shape, dom, P, timeout_ms)
    todo = [pr for pr in paths if case is None or pr.error is not None or case in pr.value.path]
    findings = list(discharge(controller, shape, dom, P, set(only) if only else None, timeout_ms,
                              (solver, todo)))
    res = ShapeResult(shape, findings, len(paths), [repr(p.error) for p in paths if p.error is not None])
    res.seconds = time.perf_counter() - t0
    return res


def _all_witnesses(controller: str, dom: Domain, P: Params, results: list[ShapeResult], timeout_ms: int,
                   case: str | None = None) -> None:
    """``vacuity`` needs one witness per case id, not one per shape: shapes are visited in
    order, each explored again (cheap) only while it can still supply a missing case.
    With ``case`` only that case's witness is sought (the report shows no other)."""
    reached = {c for r in results for f in r.findings for c in f.path if case in (None, c)}
    have: set[str] = set()
    for r in results:
        missing = reached - have
        if not missing:
            return
        if not any(c in missing for f in r.findings for c in f.path):
            continue
        t0 = time.perf_counter()
        _sampled_witnesses(controller, r.shape, dom, P, r, missing)
        have |= set(r.witnesses)
        missing = reached - have
        if not any(c in missing for f in r.findings for c in f.path):
            r.seconds += time.perf_counter() - t0
            continue
        solver, paths = explore_shape(controller, r.shape, dom, P, timeout_ms)
        _witnesses(controller, r.shape, dom, P, r, solver, [pr for pr in paths if pr.error is None and any(
            c in missing for c in pr.value.path)])
        have |= set(r.witnesses)
        r.seconds += time.perf_counter() - t0


#: Where ``_sampled_witnesses`` draws nine states in ten (a search heuristic: a witness
#: is confirmed exactly, wherever it was found).
TYPICAL = {"R.v": (Fraction(1), DEFAULT.v_ramp), "x": (Fraction(-700), Fraction(300)),
           "v": (DEFAULT.v_min, DEFAULT.v_max)}


def _sampled_witnesses(controller: str, shape: Shape, dom: Domain, P: Params, res: ShapeResult,
                       missing: set[str], n: int = 2000, seed: int = 0) -> None:
    """Witnesses are states, however found: seeded random states of the domain box,
    run through the controller over floats, then — for a path with a missing case —
    confirmed like any other witness (exactly inside the domain, exact run takes the
    path).  Only a state where ``plan`` itself — what a SUMO replay runs — takes the path
    is a witness: a state that only ``decide`` for the shape's p takes says nothing about
    what runs.  z3 is asked only for what sampling misses."""
    import random

    from mergeproof.strategies.arith import FLOAT, Undefined

    from .core.recheck import neighbourhood as concrete

    rng = random.Random(seed)
    names = state_names(shape)
    box = {"R.x": dom.R_x, "R.v": dom.R_v}
    for nm in names:
        if not nm.startswith("R."):
            box[nm] = dom.main_x if nm.endswith(".x") else dom.main_v
    # Mostly where merges happen (the paper's speeds, p near the acceleration lane): the
    # domain's edges (R at rest, a stopped mainline far upstream) mostly fall back.
    typical = {nm: (max(lo, t[0]), min(hi, t[1])) for nm, (lo, hi) in box.items()
               for t in [TYPICAL.get(nm.split(".")[1] if not nm.startswith("R.") else nm, (lo, hi))]}
    for k in range(n):
        if not missing - set(res.witnesses):
            break
        use = typical if k % 10 else box
        draw = {nm: rng.uniform(float(lo), float(hi)) for nm, (lo, hi) in use.items() if nm in names}
        # Neighbours placed around p (the domain wants p-1 and q ahead, p+1 and q+1 behind);
        # a gap of gap.accept (no p) around a point of the mainline near R.
        centre = draw["p.x"] if "p.x" in draw else draw["R.x"] + rng.uniform(-60.0, 60.0)
        for nm, sign in (("pm1.x", 1), ("q.x", 1), ("pp1.x", -1), ("qp1.x", -1)):
            if nm in draw:
                draw[nm] = centre + sign * rng.uniform(0.0, 120.0)
        values = {nm: Fraction(round(x * 100), 100) for nm, x in draw.items()}
        if not in_domain(shape, dom, P, values):
            continue
        try:
            path = decide_or_fallback(FLOAT, P, concrete(shape, values, FLOAT), controller).path
        except Undefined:
            continue
        if any(c in missing and c not in res.witnesses for c in path) and recheck.takes_path(
                controller, shape, values, P, path):
            if recheck.plan_takes(controller, shape, values, P, path):
                for c in path:
                    res.witnesses.setdefault(c, values)


def _witnesses(controller: str, shape: Shape, dom: Domain, P: Params, res: ShapeResult, solver: Solver,
               paths: list[PathResult]) -> None:
    """One exactly re-checked witness state per case id taken on this shape (``vacuity``)."""
    names = state_names(shape)
    for pr in paths:
        if pr.error is not None or not [c for c in pr.value.path if c not in res.witnesses]:
            continue
        if "exits" in pr.extra:
            # The unconditional fallback: a witness is a state where one of reference's
            # checks fails, so that the controller really falls back.
            queries = [list(e.axioms) + list(e.pc) + [z3.Not(e.cond)] for e in pr.extra["exits"]]
        else:
            queries = [pr.axioms + pr.guards + defined(pr)]
        for q in queries:
            if _witness(controller, shape, dom, P, res, solver, q, pr.value.path, names):
                break


def _witness(controller: str, shape: Shape, dom: Domain, P: Params, res: ShapeResult, solver: Solver,
             query: list[z3.BoolRef], path: tuple[str, ...], names: list[str]) -> bool:
    r, m = solver.check(query, short=True)
    if r != "sat" or m is None:
        return False
    for values in candidates(m, names):
        if in_domain(shape, dom, P, values) and recheck.plan_takes(controller, shape, values, P, path):
            for c in path:
                res.witnesses.setdefault(c, values)
            return True
    return False


def prove(controller: str | Controller = "reference", dom: Domain | None = None, P: Params = DEFAULT,
          case: str | None = None, obligation: str | None = None, workers: int = 2,
          timeout_ms: int = 10_000, progress: Callable[[int, int], None] | None = None,
          shape_list: list[Shape] | None = None, cache: Cache | None = None
          ) -> tuple[dict, list[ShapeResult]]:
    dom = dom or Domain()
    ctl = as_controller(controller)
    controller = ctl.name  # jobs carry the spec string: a worker resolves it again
    # merge.proved rests on every obligation of the merging paths: they are all checked.
    only = frozenset([obligation]) if obligation and obligation != "merge.proved" else None
    todo = for_controller(controller, shape_list)
    # merge.proved is about every merging path: only a run over every shape can state it
    # (``check`` hands its list even when it is all of them).
    every_shape = len(todo) == len(for_controller(controller))
    if case:
        # Only the shapes whose paths may pass through the case are explored at all.
        todo = [s for s in todo if case in reachable(controller, s)]
    if obligation == "shield":
        todo = []  # not about any path: the shield's own proof only
    jobs: list[Job] = [(controller, s, dom, P, only, timeout_ms, case) for s in todo]
    # ``check`` caches each shape's proof by content (verify/cache.py).
    unit = prove_shape if cache is None else cache.wrap("prove_shape", prove_shape)
    t0 = time.perf_counter()
    results: list[ShapeResult] = []
    if workers > 1:
        with mp.get_context("spawn").Pool(workers, exit_with_parent, (os.getpid(),)) as pool:
            for i, r in enumerate(pool.imap(unit, jobs)):
                results.append(r)
                if progress:
                    progress(i + 1, len(jobs))
    else:
        for i, j in enumerate(jobs):
            results.append(unit(j))
            if progress:
                progress(i + 1, len(jobs))
    if only is None or "vacuity" in only:
        _all_witnesses(controller, dom, P, results, timeout_ms, case)
    report = assemble(controller, dom, P, results, case, obligation, time.perf_counter() - t0)
    if ctl.checked and obligation is None and not case:
        # What carries the shape proofs to whole states (README, "Whole states"): the
        # premise of ``plan``'s whole-state checks, which only a checked controller applies;
        # about every path at once, like coverage, so not part of a report about one case.
        report["lemmas"] = pair.prove_all(P)
    if obligation in (None, "merge.proved") and not case and every_shape:
        entry = merge_proved(report)
        if obligation:
            report["obligations"] = []
            report["summary"] = {k: 0 for k in RANK} | {"seconds": report["summary"]["seconds"]}
        report["obligations"].append(entry)
        report["summary"][entry["status"]] += 1
    if ctl.shield and obligation in (None, "shield") and not case:
        # The braking model's runtime shield: one entry per (part, type pair), no path.
        sh = [{**e, "path": [], "instances": 1, "counterexample": None}
              for e in prove_shield(P) + prove_reach(P)]
        report["obligations"] += sh
        for k in RANK:
            report["summary"][k] += sum(1 for e in sh if e["status"] == k)
    return report, results


def merge_proved(report: dict) -> dict:
    """SPEC §3 ``merge.proved``: every path on which R merges has all its obligations
    proved, in both traffic models, with coverage and (reference) the pair lemmas that
    carry them to whole states.  The replay and the experiment merge only on plans of
    those paths (R's lane-change mode is 0 otherwise); they count any other merge at run
    time (``unplanned_merges``, the replay's ``decisions``)."""
    merging = sorted({tuple(e["path"]) for e in report["obligations"]
                      if e["id"] == "gap.merge" and e["path"] and e["path"] != ["fallback"]})
    rest = [e for e in report["obligations"] if tuple(e["path"]) in merging or e["id"] == "coverage"]
    rest += report.get("lemmas", [])
    worst = max((e["status"] for e in rest), key=lambda k: RANK[k], default="unknown")
    bad = [f"{e.get('id', 'lemma')} on {' > '.join(e.get('path', [])) or '-'}"
           for e in rest if e["status"] != "proved"]
    names = ", ".join(" > ".join(p) for p in merging)
    note = f"{len(merging)} merging paths, every obligation proved: {names}" if not bad else \
        "not proved: " + "; ".join(bad[:5])
    return {"id": "merge.proved", "path": [], "status": worst if merging else "unknown", "seconds": 0.0,
            "instances": len(merging), "counterexample": None, "note": note}


def applicable(path: tuple[str, ...], only: str | None) -> list[tuple[str, str]]:
    """The (obligation, traffic model) every path of this kind must have been checked for
    (SPEC §3; each gap.* in both models of §7)."""
    if not path:
        return []
    obs = ["speed", "lane.end"]
    if path != ("fallback",):  # the fallback plan moves R alone, on the ramp: no pair to check
        obs += ["gap.merge", "gap.continuous"]
    if path[0].startswith("lc."):
        obs.append("gap.lane_change")
    models = {o: TRAFFIC if o.startswith("gap.") else TRAFFIC[:1] for o in obs}
    return [(o, m) for o in obs if only in (None, o) for m in models[o]]


def assemble(controller: str, dom: Domain, P: Params, results: list[ShapeResult], case: str | None,
             obligation: str | None, seconds: float) -> dict:
    agg: dict[tuple[str, tuple[str, ...], str], dict] = {}
    for res in results:
        for f in res.findings:
            if case and case not in f.path:
                continue
            key = (f.obligation, f.path, f.traffic)
            e = agg.setdefault(key, {"id": f.obligation, "path": list(f.path), "traffic": f.traffic,
                                     "status": "proved", "seconds": 0.0, "counterexample": None,
                                     "instances": 0, "_best": None})
            e["instances"] += 1
            e["seconds"] += f.seconds
            if RANK[f.status] > RANK[e["status"]]:
                e["status"] = f.status
                e["note"] = f.note
            if f.status == "counterexample" and f.values is not None:
                cand = (size(f.values), f)
                if e["_best"] is None or cand[0] < e["_best"][0]:
                    e["_best"] = cand
    # An obligation that applies to an explored path but produced no instance is unknown,
    # not absent: a verifier that stops stating a check must not read as a clean table.
    for path in {p for ob, p, _ in agg if ob == "actuation"}:  # paths with a plan to check
        for ob, model in applicable(path, obligation):
            agg.setdefault((ob, path, model), {
                "id": ob, "path": list(path), "traffic": model, "status": "unknown", "seconds": 0.0,
                "counterexample": None, "instances": 0, "_best": None,
                "note": "applies to this path, but no instance was checked"})
    entries = []
    for (ob, path, model), e in sorted(agg.items(), key=lambda kv: (kv[0][1], kv[0][0], kv[0][2])):
        best = e.pop("_best")
        if best is not None:
            f: Finding = best[1]
            tag = "-braking" if model == "braking" else ""
            e["counterexample"] = scenario(
                f"{controller}-{ob}{tag}-{'-'.join(path)}".replace(".", "_").replace(":", "-"),
                f"{ob} ({model} traffic) fails on path {list(path)} ({f.detail}); margin "
                f"{'n/a' if f.margin is None else f'{f.margin:.4f} m'}; {f.note}; shape {f.shape.key}",
                f.shape, f.values)  # type: ignore[arg-type]
        e["seconds"] = round(e["seconds"], 3)
        entries.append(e)
    if obligation in (None, "coverage") and not case:
        errs = [f"{r.shape.key}: {e}" for r in results for e in r.errors]
        entries.append({"id": "coverage", "path": [], "status": "proved" if not errs else "counterexample",
                        "seconds": 0.0, "counterexample": None, "instances": sum(r.paths for r in results),
                        "note": "exhaustive symbolic exploration; branch sides pruned only on unsat; "
                                "paths are disjoint by construction" if not errs else "; ".join(errs[:3])})
    if obligation in (None, "vacuity"):
        seen: dict[str, tuple[Shape, dict]] = {}
        for r in results:
            for c, vals in r.witnesses.items():
                seen.setdefault(c, (r.shape, vals))
        reached = {c for r in results for f in r.findings for c in f.path}
        for c in CASE_IDS:
            if case and c != case:
                continue
            if c not in reached and c not in seen:
                continue  # this controller never takes this case (e.g. fallback for paper)
            w = seen.get(c)
            entries.append({"id": "vacuity", "path": [c], "status": "proved" if w else "unknown",
                            "seconds": 0.0, "instances": 1,
                            "counterexample": scenario(
                                f"witness-{controller}-{c}".replace(".", "_").replace(":", "-"),
                                f"a state inside the domain that takes {c}", w[0], w[1]) if w else None})
    summary = {k: sum(1 for e in entries if e["status"] == k) for k in RANK}
    summary["seconds"] = round(seconds, 3)
    return {"format": "mergeproof.proof/1", "controller": controller, "z3": z3.get_version_string(),
            "domain": dom.describe(P), "obligations": entries, "summary": summary}


def run(args) -> int:  # noqa: ANN001 - argparse namespace
    from .cli import print_json
    from .progress import stage

    bar = stage("proving shapes")
    # Checked before any work: a filter that selects nothing exits 2 (``narrow.select``).
    sel = select(args.controller, getattr(args, "shapes", None), args.case, args.obligation)
    report, _ = prove(args.controller, case=args.case, obligation=args.obligation, progress=bar,
                      shape_list=list(sel.shapes) if sel.partial else None)
    if not report["obligations"]:
        # What the structure allowed, the exploration did not find: still nothing to report.
        opt, val = ("--obligation", args.obligation) if args.obligation else ("--case", args.case)
        raise InputError(opt, str(val), f"selects nothing: no explored path of {args.controller} "
                         f"has an instance of it{f' through {args.case}' if args.case else ''}")
    if sel.partial:
        report["domain"]["PARTIAL RUN"] = sel.describe()
    from .crosscheck import cross_checked

    disagree = cross_checked(args, report, list(sel.shapes))
    if args.json:
        print_json(report)
    else:
        print_text(report)
    lemmas_ok = all(e["status"] == "proved" for e in report.get("lemmas", []))
    # A partial run falls short however it went, as in ``mergeproof check``: it proves less.
    held = report["summary"]["proved"] == len(report["obligations"]) and lemmas_ok and not sel.partial
    return 0 if held and not disagree else 1


def print_text(report: dict) -> None:
    s = report["summary"]
    if "PARTIAL RUN" in report["domain"]:
        print(f"PARTIAL RUN: {report['domain']['PARTIAL RUN']}")
    print(f"controller {report['controller']}  z3 {report['z3']}  proved {s['proved']}  "
          f"counterexample {s['counterexample']}  unknown {s['unknown']}  {s['seconds']} s")
    for e in report["obligations"]:
        if e["status"] != "proved":
            print(f"  {e['status']:<14} {e['id']:<16} {' > '.join(e['path'])}  {e.get('note', '')[:100]}")
