"""``mergeproof fuzz``: Hypothesis searches the proof domain from the other side.

It draws neighbourhood states (shape and numbers inside ``Domain``), runs the
controller's own code exactly (``ExactArith``), evaluates the same obligation
predicates as the proofs on the physical plan, and lets Hypothesis shrink the first
violation it finds; each shrunk state is written as a scenario.
"""

from __future__ import annotations

import sys
from fractions import Fraction
from pathlib import Path

from hypothesis import HealthCheck, Phase, given, seed, settings
from hypothesis import strategies as st

from scenarios.atomic import write_atomic
from scenarios.scenario import dumps, validate
from strategies.arith import ExactArith, Undecided, Undefined
from strategies.controllers import decide_or_fallback
from strategies.params import DEFAULT, Params

from .core.domain import Domain, Shape, shapes
from .core.engine import in_domain, state_names
from .core.obligations import checks, physical
from .core.recheck import _timed, neighbourhood
from .counterexample import scenario


def _decimal(lo: Fraction, hi: Fraction) -> st.SearchStrategy[Fraction]:
    """Decimals with two places in [lo, hi]: what a person would write in a scenario."""
    a, b = int(-(-lo * 100 // 1)), int(hi * 100 // 1)
    return st.integers(a, b).map(lambda k: Fraction(k, 100))


def states(dom: Domain, P: Params) -> st.SearchStrategy[tuple[Shape, dict[str, Fraction]]]:
    def for_shape(shape: Shape) -> st.SearchStrategy[tuple[Shape, dict[str, Fraction]]]:
        names = state_names(shape)
        parts = {n: _decimal(*(dom.R_x if n == "R.x" else dom.R_v if n == "R.v"
                               else dom.main_x if n.endswith(".x") else dom.main_v)) for n in names}
        return st.fixed_dictionaries(parts).filter(lambda v: in_domain(shape, dom, P, v)).map(
            lambda v: (shape, v))
    return st.sampled_from(shapes()).flatmap(for_shape)


def violations(controller: str, shape: Shape, values: dict[str, Fraction], dom: Domain, P: Params
               ) -> list[tuple[str, tuple[str, ...], str, float]]:
    """(obligation, path, detail, margin) of every obligation the exact run violates."""
    ar = ExactArith()
    try:
        plan = decide_or_fallback(ar, P, neighbourhood(shape, values, ar), controller)
    except Undefined as e:
        return [("defined", (), str(e), 0.0)]
    except Undecided:
        return []
    if not plan.vehicles:
        return [("defined", plan.path, plan.note, 0.0)] if "Eq" in plan.note else []
    out = []
    try:
        nb = neighbourhood(shape, values, ar)
        phys = physical(ar, P, plan)
        for chk in checks(ar, P, plan, nb, ar.num(dom.post_merge)):
            if chk.interval is None and chk.obligation in ("actuation", "speed", "lane.end"):
                if not chk.holds(ar, None):
                    out.append((chk.obligation, plan.path, chk.detail, 0.0))
        for chk in checks(ar, P, phys, nb, ar.num(dom.post_merge)):
            if chk.obligation in ("gap.merge", "gap.lane_change") and not chk.holds(ar, None):
                out.append((chk.obligation, plan.path, chk.detail, 0.0))
            if chk.interval is not None:
                v = _timed(ar, P, phys, nb, chk, None)
                if v.confirmed:
                    out.append((chk.obligation, plan.path, chk.detail, v.margin or 0.0))
    except Undecided:
        return out
    return out


def run(args) -> int:  # noqa: ANN001 - argparse namespace
    from .cli import print_json

    dom = Domain()
    out = Path(getattr(args, "out", None) or f"reports/fuzz/{args.controller}")
    found = search(args.controller, args.examples or 300, args.seed or 0, dom, DEFAULT)
    files = []
    for f in found:
        obj = scenario(f["name"], f["description"], f["shape"], f["values"])
        p = out / f"{obj['name']}.json"
        write_atomic(p, dumps(validate(obj, str(p))))
        files.append(str(p))
        f["scenario"] = obj
    if args.json:
        print_json({"format": "mergeproof.fuzz/1", "controller": args.controller,
                    "counterexamples": [f["scenario"] for f in found]})
    else:
        where = f", written to {out}/" if found else ""
        print(f"{len(found)} shrunk counterexamples for {args.controller}{where}")
        for f in found:
            print(f"  {f['obligation']:<16} {' > '.join(f['path'])}  {f['scenario']['name']}")
    return 1 if found else 0


def search(controller: str, examples: int, seed_: int, dom: Domain, P: Params) -> list[dict]:
    """Hypothesis search: each round finds and shrinks one new violated (obligation, path)."""
    found: dict[tuple[str, tuple[str, ...]], dict] = {}
    for rnd in range(8):
        box: list = []

        @settings(max_examples=examples, database=None, deadline=None,
                  suppress_health_check=list(HealthCheck), phases=[Phase.generate, Phase.shrink])
        @seed(seed_ * 7919 + rnd)
        @given(states(dom, P))
        def prop(sv: tuple[Shape, dict[str, Fraction]]) -> None:
            shape, values = sv
            new = [v for v in violations(controller, shape, values, dom, P) if (v[0], v[1]) not in found]
            if new:
                box[:] = [(shape, values, new[0])]  # noqa: B023 - read right after prop() returns
                raise AssertionError(new[0])

        try:
            prop()
        except AssertionError:
            shape, values, (ob, path, detail, margin) = box[0]
            name = f"fuzz-{controller}-{ob}-{'-'.join(path) or 'none'}".replace(".", "_")
            found[(ob, path)] = {
                "obligation": ob, "path": path, "shape": shape, "values": values, "name": name,
                "description": f"Hypothesis, shrunk: {ob} fails on {list(path)} ({detail}); "
                               f"violation margin {margin:.4f} m; shape {shape.key}"}
            print(f"  fuzz: {ob} on {' > '.join(path)}", file=sys.stderr)
            continue
        break
    return list(found.values())


__all__ = ["run", "search", "states", "violations"]
