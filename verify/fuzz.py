"""``mergeproof fuzz``: Hypothesis searches the proof domain from the other side.

It draws neighbourhood states (shape and numbers inside ``Domain``), runs the
controller's own code exactly (``ExactArith``), evaluates the same obligation
predicates as the proofs on the physical plan — in both traffic models of SPEC §7 — and
lets Hypothesis shrink the first violation it finds.  Each shrunk violation is re-checked
by the trusted core (``recheck.violation`` in its model) before it is reported and written
as a scenario; a ``braking`` one with the same SPEC §4 ``actions`` as ``corners``
(``counterexample.braking_scenario``), or, when its leader is planned or plan() would take
another path, reported without a file (the reason in the report).
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from fractions import Fraction

from hypothesis import HealthCheck, Phase, given, seed, settings
from hypothesis import strategies as st
from mergeproof.scenarios.atomic import write_atomic
from mergeproof.scenarios.campaign import Campaign
from mergeproof.scenarios.scenario import dumps, validate
from mergeproof.strategies.arith import ExactArith, Num, Undecided, Undefined
from mergeproof.strategies.controllers import decide_or_fallback
from mergeproof.strategies.params import DEFAULT, Params
from mergeproof.strategies.plan import Plan
from mergeproof.strategies.state import Neighbourhood

from .core import recheck
from .core.domain import Domain, Shape, for_controller
from .core.engine import in_domain, state_names
from .core.obligations import Check, checks, everyone, physical, position_at
from .core.recheck import failing_instant, neighbourhood
from .counterexample import braking_scenario, scenario

#: Hypothesis rounds; each finds (and shrinks) one new violation.
ROUNDS = 16


def _decimal(lo: Fraction, hi: Fraction) -> st.SearchStrategy[Fraction]:
    """Decimals with two places in [lo, hi]: what a person would write in a scenario."""
    a, b = int(-(-lo * 100 // 1)), int(hi * 100 // 1)
    return st.integers(a, b).map(lambda k: Fraction(k, 100))


def states(dom: Domain, P: Params, controller: str = "reference", todo: list[Shape] | None = None
           ) -> st.SearchStrategy[tuple[Shape, dict[str, Fraction]]]:
    def for_shape(shape: Shape) -> st.SearchStrategy[tuple[Shape, dict[str, Fraction]]]:
        names = state_names(shape)
        parts = {n: _decimal(*(dom.R_x if n == "R.x" else dom.R_v if n == "R.v"
                               else dom.main_x if n.endswith(".x") else dom.main_v)) for n in names}
        return st.fixed_dictionaries(parts).filter(lambda v: in_domain(shape, dom, P, v)).map(
            lambda v: (shape, v))
    return st.sampled_from(for_controller(controller, todo)).flatmap(for_shape)


@dataclass(frozen=True)
class Violation:
    """One obligation instance the exact run violates (``t``: a violating instant of a timed one)."""

    obligation: str
    path: tuple[str, ...]
    detail: str
    traffic: str = "constant"
    t: Fraction | None = None
    # braking model: the pair's leader at t is outside the plan (SPEC §4 actions) and §3.2.1
    # hands the state to the shape's p (so that plan() takes the path)
    scriptable: bool = False

    @property
    def key(self) -> tuple[str, tuple[str, ...], str]:
        return (self.obligation, self.path, self.traffic)


def violations(controller: str, shape: Shape, values: dict[str, Fraction], dom: Domain, P: Params
               ) -> list[Violation]:
    """Every obligation instance, in both traffic models, the exact run violates: commands
    as planned, gaps on the physical plan (timed ones at ``recheck.failing_instant``)."""
    ar = ExactArith()
    try:
        plan = decide_or_fallback(ar, P, neighbourhood(shape, values, ar), controller)
    except Undefined as e:
        return [Violation("defined", (), str(e))]
    except Undecided:
        return []
    if not plan.vehicles:
        return [Violation("defined", plan.path, plan.note)] if "Eq" in plan.note else []
    out = []
    try:
        nb = neighbourhood(shape, values, ar)
        phys = physical(ar, P, plan)
        for chk in checks(ar, P, plan, nb, ar.num(dom.post_merge)):
            if chk.interval is None and chk.obligation in ("actuation", "speed", "lane.end"):
                if not chk.holds(ar, None):
                    out.append(Violation(chk.obligation, plan.path, chk.detail))
        for chk in checks(ar, P, phys, nb, ar.num(dom.post_merge)):
            if chk.obligation not in ("gap.merge", "gap.lane_change", "gap.continuous"):
                continue
            if chk.interval is None:
                if not chk.holds(ar, None):
                    out.append(Violation(chk.obligation, plan.path, chk.detail, chk.traffic))
                continue
            t = failing_instant(ar, P, phys, nb, chk)
            if t is not None:
                out.append(Violation(chk.obligation, plan.path, chk.detail, chk.traffic, t.mid(),
                                     chk.traffic == "braking" and leader_free(ar, phys, nb, chk, t)
                                     and recheck.selected(shape, values, P, controller, plan.path)))
    except Undecided:
        return out
    return out


def leader_free(ar: ExactArith, phys: Plan, nb: Neighbourhood, chk: Check, t: Num) -> bool:
    """Is the vehicle ahead of the check's pair at t one the plan leaves alone?"""
    vs, planned = everyone(ar, phys, nb)
    a, b = (next(v for v in vs if v.id == i) for i in chk.pair)  # type: ignore[union-attr]
    lead = b if ar.lt(position_at(ar, a.traj, t), position_at(ar, b.traj, t)) else a
    return lead.id not in planned


def confirm(controller: str, shape: Shape, values: dict[str, Fraction], dom: Domain, P: Params, v: Violation
            ) -> recheck.Verdict:
    """The exact re-check of the trusted core (``recheck.violation``) of one violation."""
    vals = values if v.t is None else dict(values, t=v.t)
    return recheck.violation(controller, shape, vals, dom, P, v.path, v.obligation, v.detail, v.traffic)


def run(args) -> int:  # noqa: ANN001 - argparse namespace
    from mergeproof.scenarios.files import output_dir

    from .campaign import from_args
    from .cli import OUT_ROOT, print_json

    dom = Domain()
    # Checked before the search: a bad --out must not cost one.
    out = output_dir(args.out or f"{OUT_ROOT}/fuzz/{args.controller}")
    with from_args(args, "fuzz") as pool:
        found = search(args.controller, args.examples, args.seed, dom, DEFAULT, pool)
    files = []
    for f in found:
        if f["scenario"] is None:
            continue
        p = out / f"{f['scenario']['name']}.json"
        write_atomic(p, dumps(validate(f["scenario"], str(p))))
        files.append(str(p))
    if args.json:
        print_json({"format": "mergeproof.fuzz/1", "controller": args.controller,
                    "counterexamples": [f["scenario"] or f["state"] for f in found],
                    "findings": [{"id": f["obligation"], "path": list(f["path"]), "traffic": f["traffic"],
                                  "written": f["scenario"] is not None, "note": f["note"]} for f in found]})
        print(f"mergeproof fuzz: {len(files)} written to {out}/", file=sys.stderr)
    else:
        print(f"{len(found)} shrunk counterexamples for {args.controller}, {len(files)} written to {out}/")
        for f in found:
            name = f["scenario"]["name"] if f["scenario"] else f"(not written: {f['note']})"
            print(f"  {f['obligation']:<16} {f['traffic']:<8} {' > '.join(f['path'])}  {name}")
    return 1 if found else 0


#: The search is split into this many parts, a fixed share of the shapes each, whatever
#: ``--workers`` is: each part's rounds are sequential (a round looks for what the earlier
#: ones have not found), the parts are independent and merged in their order.
PARTS = 4


def search(controller: str, examples: int, seed_: int, dom: Domain, P: Params, pool: Campaign | None = None,
           rounds: int = ROUNDS) -> list[dict]:
    """Hypothesis search of every part (``search_part``: shapes k, k + PARTS, ...; seed
    ``seed_ * PARTS + k``; ``examples / PARTS`` examples a round), merged in part order: a
    (obligation, path, traffic) keeps its first finding, unless a later one has a scenario
    where it has none.  The same bytes for any executor."""
    todo = for_controller(controller)
    jobs = [(controller, -(-examples // PARTS), seed_ * PARTS + k, dom, P, todo[k::PARTS], rounds)
            for k in range(PARTS) if todo[k::PARTS]]
    found: dict[tuple[str, tuple[str, ...], str], dict] = {}
    for part in (pool or Campaign()).map(search_part, jobs, lambda j: f"fuzz part seed {j[2]}"):
        for f in part:
            key = (f["obligation"], f["path"], f["traffic"])
            if key not in found or (found[key]["scenario"] is None and f["scenario"] is not None):
                found[key] = f
    return list(found.values())


def search_part(job: tuple[str, int, int, Domain, Params, list[Shape], int]) -> list[dict]:
    """One part: each of its rounds finds and shrinks one new violated (obligation, path)."""
    controller, examples, seed_, dom, P, todo, rounds = job
    found: dict[tuple[str, tuple[str, ...], str], dict] = {}
    for rnd in range(rounds):
        box: list = []

        @settings(max_examples=examples, database=None, deadline=None,
                  suppress_health_check=list(HealthCheck), phases=[Phase.generate, Phase.shrink])
        @seed(seed_ * 7919 + rnd)
        @given(states(dom, P, controller, todo))
        def prop(sv: tuple[Shape, dict[str, Fraction]]) -> None:
            shape, values = sv
            # A braking key found only with a planned leader stays open for a scriptable one.
            new = [v for v in violations(controller, shape, values, dom, P) if v.key not in found
                   or (v.scriptable and found[v.key]["scenario"] is None)]
            new.sort(key=lambda v: not v.scriptable)
            if new:
                box[:] = [(shape, values, new[0])]  # noqa: B023 - read right after prop() returns
                raise AssertionError(new[0])

        try:
            prop()
        except AssertionError:
            shape, values, v = box[0]
            found[v.key] = finding(controller, shape, values, v, dom, P)
            print(f"  fuzz: {v.obligation} ({v.traffic}) on {' > '.join(v.path)}", file=sys.stderr)
            continue
        break
    # Only what the exact re-check confirms is a counterexample (the rest is never reported).
    return [f for f in found.values() if f["confirmed"]]


def finding(controller: str, shape: Shape, values: dict[str, Fraction], v: Violation, dom: Domain, P: Params
            ) -> dict:
    """A shrunk violation, re-checked exactly, with its scenario: braking-model ones with
    ``actions`` (``counterexample.braking_scenario``), or None and why not."""
    verdict = confirm(controller, shape, values, dom, P, v)
    model = "-braking" if v.traffic == "braking" else ""
    name = f"fuzz-{controller}-{v.obligation}{model}-{'-'.join(v.path) or 'none'}"
    name = name.replace(".", "_").replace(":", "-")
    margin = f"{verdict.margin:.4f} m" if verdict.margin is not None else "n/a"
    desc = (f"Hypothesis, shrunk: {v.obligation} ({v.traffic} traffic model) fails on {list(v.path)} "
            f"({v.detail}); violation margin {margin}; {verdict.note}; shape {shape.key}")
    state = scenario(name, desc, shape, values, P=P)
    out = {"obligation": v.obligation, "path": v.path, "traffic": v.traffic, "detail": v.detail,
           "shape": shape, "values": values, "name": name, "description": desc, "state": state,
           "confirmed": verdict.confirmed}
    if not verdict.confirmed:
        out.update(scenario=None, outcome="not_confirmed", note=f"exact re-check: {verdict.note}")
    elif v.traffic == "braking":
        vals = values if v.t is None else dict(values, t=v.t)
        obj, outcome, note = braking_scenario(controller, name, desc, shape, vals, dom, P, v.path,
                                              v.obligation, v.detail)
        out.update(scenario=obj, outcome=outcome, note=note)
        if obj is None:
            out["state"]["description"] += f"; no action scenario written ({outcome}): {note}"
    else:
        out.update(scenario=state, outcome="written", note="")
    return out


__all__ = ["PARTS", "Violation", "confirm", "finding", "run", "search", "search_part", "states", "violations"]
