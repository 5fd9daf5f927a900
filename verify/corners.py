"""``mergeproof corners``: several diverse, exactly re-checked counterexamples per
violated (obligation, path), each written as a scenario file.

Diversity: after each confirmed counterexample the region around it is blocked (every
state variable within 5% of its range of the found value is excluded as a whole) and
z3 is asked again, up to ``--max`` per (obligation, path, traffic model).

Both traffic models of SPEC §7: every ``Check`` of ``checks()`` is searched and re-checked
in its own model (``recheck.violation(..., traffic)``).  A ``braking`` counterexample is
written with SPEC §4 ``actions`` (``counterexample.braking_scenario``: the leader of the
pair brakes at its decel from the instant t* where Room_ρ fails).  Violations whose leader
is outside the plan are asked for first; one whose leader is planned is reported (the
proof result) but has no action scenario (a scripted vehicle is outside every plan), and
neither has one whose file would make ``plan()`` take another path: both are counted
(``braking_scenarios`` of the report).
"""

from __future__ import annotations

import sys
import time
from contextlib import nullcontext
from fractions import Fraction
from pathlib import Path

import z3
from mergeproof.scenarios.atomic import write_atomic
from mergeproof.scenarios.campaign import Campaign, campaign
from mergeproof.scenarios.scenario import dumps, validate
from mergeproof.strategies.params import DEFAULT, Params
from mergeproof.strategies.state import first_candidate

from .cache import Cache
from .core import recheck
from .core.domain import Domain, Shape, for_controller, symbolic_state
from .core.engine import candidates, defined, explore_shape, fresh_context, in_domain, state_names
from .core.obligations import checks, everyone, position_at
from .core.symbolic import SymArith
from .counterexample import NOT_WRITTEN, braking_scenario, braking_script, scenario

SPAN = Fraction(5, 100)
SELECT_MS = 1_000  # budget of a query that also asks for §3.2.1 to pick p
MOVING = 5  # m/s: the speed a scripted leader at least has when its braking starts
AHEAD_MS = 3_000  # budget of a braking query that asks for the unplanned vehicle to lead


def _ranges(shape: Shape, dom: Domain) -> dict[str, Fraction]:
    out = {}
    for n in state_names(shape):
        veh, c = n.split(".")
        if veh == "R":
            lo, hi = dom.R_x if c == "x" else dom.R_v
        else:
            lo, hi = dom.main_x if c == "x" else dom.main_v
        out[n] = (hi - lo) * SPAN
    return out


def _block(values: dict[str, Fraction], width: dict[str, Fraction]) -> z3.BoolRef:
    return z3.Or(*[z3.Or(z3.Real(n) <= z3.RealVal(str(v - width[n])),
                         z3.Real(n) >= z3.RealVal(str(v + width[n]))) for n, v in values.items()])


def corners_shape(job: tuple[str, Shape, Domain, Params, int, int, int]) -> list[dict]:
    """Counterexamples of one shape: dicts with obligation, path, detail, values, margin, note."""
    controller, shape, dom, P, max_per, seed, timeout_ms = job
    fresh_context()
    solver, paths = explore_shape(controller, shape, dom, P, timeout_ms)
    nb, _ = symbolic_state(shape, dom, P)
    solver.seed = seed
    names = state_names(shape)
    width = _ranges(shape, dom)
    sel = SymArith([], tag="sel.", fast=True)
    others = [v for v in (nb.pm1, nb.pp1) if v is not None]
    # A gap has no §3.2.1 vehicle to ask for: whether plan() takes it is re-checked exactly.
    select = None if nb.p is None else sel.axioms + [first_candidate(sel, P, nb.R, nb.p, others)]
    found: list[dict] = []
    per: dict[tuple[str, tuple[str, ...], str], int] = {}  # (obligation, path, traffic)
    blocked: dict[tuple[str, tuple[str, ...], str], list[z3.BoolRef]] = {}  # shared by the key's paths
    for pr in paths:
        if pr.error is not None:
            continue
        plan = pr.value
        sar = SymArith([], fast=True)
        queries: list[tuple[str, str, str, bool, list[list[z3.BoolRef]], int | None]] = []
        ahead: list[tuple[str, str, str, bool, list[list[z3.BoolRef]], int | None]] = []
        for sc in pr.side:
            queries.append(("defined", f"{sc.what} in Eq {sc.eq}", "constant", False,
                            [list(sc.pc) + [z3.Not(sc.cond)]], None))
        vehicles, planned = everyone(sar, plan, nb)
        by_id = {v.id: v for v in vehicles}
        for chk in checks(sar, P, plan, nb, sar.num(dom.post_merge)):
            if chk.interval is None:
                viol = [[z3.Not(chk.holds(sar, None))]]
                queries.append((chk.obligation, chk.detail, chk.traffic, False, viol, None))
                continue
            t = z3.Real("t")
            lo, hi = chk.interval
            end = [] if hi is None else [t <= hi] if chk.closed else [t < hi]
            base = [t >= lo, t >= 0, z3.Not(chk.holds(sar, t))] + end
            queries.append((chk.obligation, chk.detail, chk.traffic, True, [base], None))
            free = [i for i in chk.pair or () if i not in planned]
            if chk.traffic == "braking" and len(free) == 1:
                # First the violations a scenario can script (SPEC §4 ``actions``): the pair's
                # leader is the vehicle outside the plan (``counterexample.braking_script``).
                u, w = by_id[free[0]], by_id[next(i for i in chk.pair if i != free[0])]  # type: ignore[union-attr]
                lead = position_at(sar, u.traj, t) > position_at(sar, w.traj, t)
                # and moving, so that braking is something it can do (the domain has traffic at rest)
                moving = u.traj.v0 >= sar.num(MOVING)
                ahead.append((chk.obligation, chk.detail, chk.traffic, True, [base + [lead, moving]],
                              AHEAD_MS))
        for obligation, detail, traffic, timed, alts, ms in ahead + queries:
            key = (obligation, plan.path, traffic)
            blocks = blocked.setdefault(key, [])
            # First states that §3.2.1 hands to p (a replay then takes this path), then,
            # only if there are none, any state of the domain.
            for viol, pick in [(v, s) for s in (select, []) if s is not None for v in alts]:
                if not pick and per.get(key, 0) > 0:
                    break
                misses = 0
                while per.get(key, 0) < max_per and misses < 2:
                    hyp = pr.axioms + pr.guards + ([] if obligation == "defined" else defined(pr))
                    # The selection adds nonlinear terms: a short try, the plain query stays.
                    r, m = solver.check(hyp + sar.axioms + viol + pick + blocks,
                                        ms=SELECT_MS if pick else ms)
                    if r != "sat" or m is None:
                        break
                    hit = None
                    tn = ["t"] if timed else []
                    for values in candidates(m, names + tn, seed):
                        if not in_domain(shape, dom, P, values):
                            continue
                        v = recheck.violation(controller, shape, values, dom, P, plan.path, obligation,
                                              detail, traffic)
                        if v.confirmed and (not pick or recheck.selected(shape, values, P, controller,
                                                                         plan.path)):
                            hit = (values, v)
                            break
                    state = hit[0] if hit else model_state(m, names)
                    found_state = {k: v for k, v in state.items() if k != "t"}
                    blocks.append(_block(found_state, width))
                    if hit is None:
                        misses += 1
                        continue
                    per[key] = per.get(key, 0) + 1
                    chosen = bool(pick) or recheck.selected(shape, hit[0], P, controller, plan.path)
                    found.append({"obligation": obligation, "path": plan.path, "detail": detail,
                                  "traffic": traffic, "shape": shape, "values": hit[0],
                                  "margin": hit[1].margin, "note": hit[1].note, "selected": chosen,
                                  "scriptable": traffic != "braking" or braking_script(
                                      controller, shape, hit[0], dom, P, plan.path, obligation, detail)[0]
                                  is not None})
    return found


def model_state(m: z3.ModelRef, names: list[str]) -> dict[str, Fraction]:
    from .core.engine import model_values

    return model_values(m, names, 6)


def corners(controller: str, max_per: int = 3, seed: int = 0, dom: Domain | None = None, P: Params = DEFAULT,
            workers: int = 2, timeout_ms: int = 10_000, shape_list: list[Shape] | None = None,
            progress=None, cache: Cache | None = None, pool: Campaign | None = None
            ) -> list[dict]:  # noqa: ANN001
    """Per-shape jobs (each in a fresh z3 context, so a shape's findings do not depend on
    where it ran), merged in shape order: the same for any ``workers`` or ``pool``."""
    dom = dom or Domain()
    todo = for_controller(controller, shape_list or None)
    jobs = [(controller, s, dom, P, max_per, seed, timeout_ms) for s in todo]
    # ``check`` caches each shape's search by content (verify/cache.py).
    unit = corners_shape if cache is None else cache.wrap("corners_shape", corners_shape)
    out: list[dict] = []
    with nullcontext(pool) if pool is not None else campaign(workers) as c:
        for i, found in enumerate(c.map(unit, jobs, lambda j: f"shape {j[1].key}")):
            out += found
            if progress:
                progress(i + 1, len(jobs))
    return script(controller, select(out, max_per), dom, P)


def select(found: list[dict], max_per: int) -> list[dict]:
    """At most ``max_per`` per (obligation, path, traffic) over all shapes, smallest states
    first (braking ones a scenario can script, and that plan() takes, before the rest);
    each gets its ``index`` within its key."""
    found = sorted(found, key=lambda f: (f["path"], f["obligation"], f["traffic"],
                                         not (f["selected"] and f["scriptable"]), not f["selected"],
                                         len(f["values"]), f["shape"].key, sorted(f["values"].items())))
    kept, count = [], {}
    for f in found:
        k = (f["obligation"], f["path"], f["traffic"])
        if count.get(k, 0) < max_per:
            count[k] = count.get(k, 0) + 1
            kept.append({**f, "index": count[k]})
    return kept


def script(controller: str, kept: list[dict], dom: Domain, P: Params) -> list[dict]:
    """Each braking-model finding with its action scenario (``counterexample.braking_scenario``):
    ``scenario`` (None if none), ``outcome`` ("written" or one of ``NOT_WRITTEN``), ``why``."""
    for f in kept:
        if f["traffic"] == "braking":
            f["scenario"], f["outcome"], f["why"] = braking_scenario(
                controller, name_of(controller, f), describe(f), f["shape"], f["values"], dom, P, f["path"],
                f["obligation"], f["detail"])
    return kept


def name_of(controller: str, f: dict) -> str:
    """File name (and scenario name) of a finding; braking-model ones say so."""
    model = "-braking" if f["traffic"] == "braking" else ""
    name = f"{controller}-{f['obligation']}{model}-{'-'.join(f['path'])}-{f['index']:02d}"
    return name.replace(".", "_").replace(":", "-")


def describe(f: dict) -> str:
    margin = "n/a" if f["margin"] is None else f"{f['margin']:.4f} m"
    chosen = "§3.2.1 picks p" if f["selected"] else "§3.2.1 picks another p (plan() takes another path)"
    return (f"counterexample to {f['obligation']} ({f['traffic']} traffic model) on path {list(f['path'])} "
            f"({f['detail']}); violation margin {margin}; {f['note']}; {chosen}; shape {f['shape'].key}")


def to_scenario(controller: str, f: dict) -> dict:
    """The finding as a scenario: a braking one with its ``actions`` when it has them, else
    the bare state, its description saying why no action scenario was written."""
    if f.get("scenario") is not None:
        return f["scenario"]
    desc = describe(f)
    if f["traffic"] == "braking":
        desc += f"; no action scenario written ({f.get('outcome')}): {f.get('why')}"
    return scenario(name_of(controller, f), desc, f["shape"], f["values"])


def braking_counts(found: list[dict]) -> dict[str, int]:
    """How many braking-model counterexamples were found and what became of each."""
    out = {"counterexamples": 0, "written": 0, **dict.fromkeys(NOT_WRITTEN, 0)}
    for f in found:
        if f["traffic"] == "braking":
            out["counterexamples"] += 1
            out[f.get("outcome") or "not_confirmed"] += 1
    return out


def report(controller: str, found: list[dict], seconds: float, dom: Domain, P: Params) -> dict:
    entries = []
    for f in found:
        e = {"id": f["obligation"], "path": list(f["path"]), "traffic": f["traffic"],
             "status": "counterexample", "seconds": 0.0, "counterexample": to_scenario(controller, f),
             "detail": f["detail"],
             "margin": None if f["margin"] is None else round(f["margin"], 6), "p_selected": f["selected"]}
        if f["traffic"] == "braking":
            e["written"] = f.get("outcome") == "written"
            e["actions"] = f.get("why", "")
        entries.append(e)
    return {"format": "mergeproof.proof/1", "controller": controller, "z3": z3.get_version_string(),
            "domain": dom.describe(P), "obligations": entries, "braking_scenarios": braking_counts(found),
            "summary": {"proved": 0, "counterexample": len(entries), "unknown": 0,
                        "seconds": round(seconds, 3)}}


def write_scenarios(rep: dict, out: Path) -> list[Path]:
    """Every entry's scenario, except braking-model ones without an action script."""
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for e in rep["obligations"]:
        if e.get("written") is False:
            continue
        obj = e["counterexample"]
        p = out / f"{obj['name']}.json"
        write_atomic(p, dumps(validate(obj, str(p))))
        paths.append(p)
    return paths


def run(args) -> int:  # noqa: ANN001 - argparse namespace
    from mergeproof.scenarios.files import output_dir

    from .campaign import from_args
    from .cli import OUT_ROOT, print_json
    from .narrow import select as selection
    from .progress import stage

    bar = stage("searching shapes")
    # Both checked before the search: a bad --out or an empty --shapes must not cost one.
    out = output_dir(args.out or f"{OUT_ROOT}/corners/{args.controller}")
    sel = selection(args.controller, getattr(args, "shapes", None))
    t0 = time.perf_counter()
    dom = Domain()
    with from_args(args, "corners") as pool:
        found = corners(args.controller, args.max, args.seed, dom, progress=bar, shape_list=list(sel.shapes),
                        pool=pool)
    rep = report(args.controller, found, time.perf_counter() - t0, dom, DEFAULT)
    if sel.partial:
        rep["domain"]["PARTIAL RUN"] = sel.describe()
    files = write_scenarios(rep, out)
    where = f"{len(files)} counterexamples for {args.controller}, written to {out}/"
    if args.json:
        print_json(rep)
        print(f"mergeproof corners: {where}", file=sys.stderr)
    else:
        if sel.partial:
            print(f"PARTIAL RUN: {sel.describe()}")
        print(where)
        for e in rep["obligations"]:
            name = e["counterexample"]["name"] if e.get("written", True) else f"(not written: {e['actions']})"
            print(f"  {e['id']:<16} {e['traffic']:<8} {' > '.join(e['path'])}  margin {e['margin']}  {name}")
        print(f"  braking model: {rep['braking_scenarios']}")
    # SPEC §6: any counterexample found falls short, written as a scenario or not (a
    # braking-model one whose script cannot be written down); a partial search that found
    # nothing has not shown that there is nothing to find.
    return 1 if rep["obligations"] or sel.partial else 0
