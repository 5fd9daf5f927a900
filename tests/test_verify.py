"""The verifier: symbolic execution, the proof of ``reference`` on one shape of every
case family, the ``paper`` counterexamples, seeded mutants the proof must catch,
determinism.

``COVER`` is the fewest shapes of ``verify.core.domain.shapes()`` whose paths take every
case id ``reference`` has and the obligation ``gap.lane_change``; the proof over all
99 shapes and the mutation score are the ``slow`` tests at the end.
"""

from __future__ import annotations

import json
from fractions import Fraction

import pytest
import z3
from mergeproof.scenarios.replay import merge_state
from mergeproof.scenarios.scenario import validate
from mergeproof.strategies.arith import FLOAT, ExactArith
from mergeproof.strategies.controllers import decide, decide_or_fallback
from mergeproof.strategies.params import DEFAULT
from mergeproof.strategies.state import Vehicle, neighbourhood
from mergeproof.verify import mutants
from mergeproof.verify.core.domain import Domain, Shape, shapes
from mergeproof.verify.core.obligations import checks
from mergeproof.verify.core.recheck import neighbourhood as exact_neighbourhood
from mergeproof.verify.core.symbolic import SymArith, explore
from mergeproof.verify.prove import CASE_IDS, merge_proved, prove

SHAPES = [shapes()[0], shapes()[1]]  # paper: R a CAV, p a CAV, without / with p+1

#: Four requirements no shape meets two of: the lane-change cases and gap.no_leader
#: need R a CAT, p a CAV and no p-1; gap.both and ramp.adjust need p-1 and p+1;
#: cav.ramp_adjust needs R a CAV; catcat.ramp_adjust R and p CATs.  These take every case:
#: 12 R=CAT p=CAV q q+1 (lc.*, adjust.p, gap.no_leader, gap.lane_change),
#: 31 R=CAT p=CAV p-1=CAV p+1=CAT q (gap.ok/lead_accel/follow_decel, ramp.*),
#: 25 R=CAT p=CAV p-1=CAV p+1=CAV (gap.both: with Room_ρ spacings (Ref-14) no state of 31
#: that plan() hands to p takes it), 54 R=CAV p=CAT p-1=CAT (cav.ramp_adjust),
#: 57 R=CAT p=CAT p-1=CAV (catcat.ramp_adjust), 76 R=CAT in a gap between two CAVs
#: (gap.accept); fallback on every one.
COVER = [shapes()[i] for i in (12, 25, 31, 54, 57, 76)]
REFERENCE_CASES = ("lc.direct", "lc.rear_yields", "lc.front_speeds", "gap.ok", "gap.no_leader",
                   "gap.lead_accel", "gap.follow_decel", "gap.both", "adjust.p", "ramp.adjust",
                   "ramp.follow_decel", "catcat.ramp_adjust", "cav.ramp_adjust", "gap.accept", "fallback")


# --------------------------------------------------------------------------------------
# (a) SymArith / explore


def _oracle(cond, axioms, guards) -> str:  # noqa: ANN001 - z3 terms
    s = z3.Solver()
    s.add(*axioms, *guards, cond)
    r = s.check()
    return "unsat" if r == z3.unsat else ("sat" if r == z3.sat else "unknown")


def test_two_decides_explore_four_paths() -> None:
    x, y = z3.Reals("x y")

    def run(ar: SymArith) -> tuple[bool, bool]:
        return ar.decide(x > 0, "a"), ar.decide(y > 0, "b")

    paths = explore(run, oracle=_oracle)
    assert sorted(p.value for p in paths) == [(False, False), (False, True), (True, False), (True, True)]
    for p in paths:
        a, b = p.value
        assert p.labels == ["a" if a else "not a", "b" if b else "not b"]
        s = z3.Solver()
        s.add(*p.guards, (x > 0) if not a else (x <= 0))
        assert s.check() == z3.unsat  # the guard really is the side taken


def test_infeasible_side_is_pruned() -> None:
    x = z3.Real("x")

    def run(ar: SymArith) -> str:
        if ar.decide(x > 0, "pos"):
            return "big" if ar.decide(x > 1, "big") else "small"
        return "neg-big" if ar.decide(x > 1, "big") else "neg"  # x <= 0 and x > 1: infeasible

    paths = explore(run, oracle=_oracle)
    assert sorted(p.value for p in paths) == ["big", "neg", "small"]
    # without an oracle nothing is pruned
    assert sorted(p.value for p in explore(run)) == ["big", "neg", "neg-big", "small"]


def test_side_conditions_recorded_for_div_sqrt_pick() -> None:
    a, b = z3.Reals("a b")
    ar = SymArith([])
    assert ar.decide(a > 2, "g")
    q = ar.div(a, b, "(9)")
    r = ar.sqrt(a - b, "(16)")
    ar.pick(b, a, b, "(5)")
    assert [(sc.what, sc.eq) for sc in ar.side] == [
        ("division by zero", "(9)"), ("square root of a negative", "(16)"), ("empty interval", "(5)")]

    def equivalent(f: z3.BoolRef, g: z3.BoolRef) -> bool:
        s = z3.Solver()
        s.add(f != g)
        return s.check() == z3.unsat

    assert equivalent(ar.side[0].cond, b != 0)
    assert equivalent(ar.side[1].cond, a - b >= 0)
    assert equivalent(ar.side[2].cond, b <= a)
    for sc in ar.side:  # recorded under the path condition of the moment
        assert len(sc.pc) == 1 and equivalent(sc.pc[0], a > 2)
    # the fresh variables are defined: q * b = a where b != 0, sqrt >= 0 and squares to its argument
    s = z3.Solver()
    s.add(*ar.axioms, a == 6, b == 2, z3.Or(q != 3, r != 2))
    assert s.check() == z3.unsat
    # a constant divisor needs no side condition; a constant zero one always fails
    ar2 = SymArith([])
    ar2.div(a, ar2.num(4), "(x)")
    assert ar2.side == []
    ar2.div(a, ar2.num(0), "(y)")
    assert z3.is_false(ar2.side[0].cond)


# --------------------------------------------------------------------------------------
# (b) reference is proved on one shape of every case family


@pytest.fixture(scope="module")
def reference_report() -> dict:
    report, _ = prove("reference", shape_list=COVER, workers=1)
    return report


def _values(scn: dict) -> dict[str, Fraction]:
    out = {}
    for v in scn["vehicles"]:
        out[f"{v['id']}.x"] = Fraction(str(v["x"]))
        out[f"{v['id']}.v"] = Fraction(str(v["v"]))
    return out


def _shape_of(scn: dict) -> Shape:
    """The shape a scenario of a counterexample or witness is written for."""
    t = {v["id"]: v["type"] for v in scn["vehicles"]}
    return Shape(t["R"], t.get("p"), t.get("pm1"), t.get("pp1"), "q" in t, "qp1" in t)


def test_reference_proved_on_every_case_family(reference_report: dict) -> None:
    r = reference_report
    assert r["format"] == "mergeproof.proof/1" and r["controller"] == "reference"
    assert r["summary"]["unknown"] == 0 and r["summary"]["counterexample"] == 0
    bad = [(e["id"], e["path"], e["status"]) for e in r["obligations"] if e["status"] != "proved"]
    assert bad == []
    assert set(REFERENCE_CASES) <= set(CASE_IDS)
    taken = {c for e in r["obligations"] if e["id"] not in ("coverage", "vacuity") for c in e["path"]}
    assert set(REFERENCE_CASES) <= taken, set(REFERENCE_CASES) - taken
    ids = {e["id"] for e in r["obligations"]}
    assert {"gap.merge", "gap.lane_change", "gap.continuous", "actuation", "speed", "lane.end", "defined",
            "coverage", "vacuity"} <= ids
    lc = {c for e in r["obligations"] if e["id"] == "gap.lane_change" for c in e["path"]}
    assert {"lc.direct", "lc.rear_yields", "lc.front_speeds"} <= lc
    cov = [e for e in r["obligations"] if e["id"] == "coverage"]
    assert len(cov) == 1 and cov[0]["status"] == "proved" and cov[0]["instances"] >= 4 * len(COVER)
    paths = {tuple(e["path"]) for e in r["obligations"] if e["id"] == "gap.merge"}
    assert ("lc.direct", "gap.both") in paths


def test_reference_vacuity_witnesses(reference_report: dict) -> None:
    """One witness per case, each a valid scenario whose exact run takes the case."""
    vac = {e["path"][0]: e for e in reference_report["obligations"] if e["id"] == "vacuity"}
    assert set(REFERENCE_CASES) <= set(vac)
    for c, e in vac.items():
        assert e["status"] == "proved", c
        scn = e["counterexample"]
        validate(json.loads(json.dumps(scn)), "<witness>")  # a valid scenario file
        shape = _shape_of(scn)
        assert shape in COVER
        ar = ExactArith()
        plan = decide_or_fallback(ar, DEFAULT, exact_neighbourhood(shape, _values(scn), ar), "reference")
        assert c in plan.path and plan.feasible, (c, plan.path)


# --------------------------------------------------------------------------------------
# (c) paper: confirmed counterexamples, reproduced by the float code


@pytest.fixture(scope="module")
def paper_report() -> dict:
    report, _ = prove("paper", shape_list=SHAPES, workers=1)
    return report


def _float_plan(scn: dict, controller: str):  # noqa: ANN202
    vs = [Vehicle(v["id"], v["type"], v["lane"], float(v["x"]), float(v["v"])) for v in scn["vehicles"]]
    state = merge_state(scn["target"], vs, DEFAULT)
    p = next(v for v in state.outer if v.id == "p")
    nb = neighbourhood(state, p)
    return decide(FLOAT, DEFAULT, nb, controller), nb


@pytest.mark.parametrize("obligation", ["actuation", "lane.end"])
def test_paper_counterexamples_reproduce(paper_report: dict, obligation: str) -> None:
    found = [e for e in paper_report["obligations"]
             if e["id"] == obligation and e["status"] == "counterexample"]
    assert found, f"no confirmed {obligation} counterexample for paper"
    for e in found:
        scn = e["counterexample"]
        validate(json.loads(json.dumps(scn)), "<counterexample>")
        plan, nb = _float_plan(scn, "paper")
        assert plan.feasible and list(plan.path) == e["path"]
        broken = [c.detail for c in checks(FLOAT, DEFAULT, plan, nb, 30.0)
                  if c.obligation == obligation and c.interval is None and not c.holds(FLOAT, None)]
        assert broken, f"float run of {scn['name']} keeps {obligation}"
        if obligation == "lane.end":
            assert not 0 <= plan.merge_x <= float(DEFAULT.L_b)
        else:
            assert any(not -float(DEFAULT.types[v.vtype].decel) <= a <= float(DEFAULT.types[v.vtype].accel)
                       for v in plan.vehicles for _, a in v.traj.segments)


def test_paper_is_not_proved(paper_report: dict) -> None:
    assert paper_report["summary"]["counterexample"] > 0


# --------------------------------------------------------------------------------------
# (d) deliberately broken references are caught


CAUGHT = {  # obligation -> a mutant of verify.mutants that breaks it on a small shape
    "lane.end": "safety.drop_lane_end",
    "actuation": "fallback.decel_x5",
    "speed": "fallback.brake_too_long",
    "defined": "ramp.drop_require_vp_gt_v0",
    "gap.merge": "nocheck.ramp.drop_S_in_D",
    "gap.continuous": "nocheck.ramp.drop_S_in_D",
    "gap.lane_change": "nocheck.lc.drop_S_in_4",
}


@pytest.mark.parametrize("obligation", sorted(CAUGHT))
def test_mutant_caught(obligation: str) -> None:
    m = mutants.BY_NAME[CAUGHT[obligation]]
    out, report = mutants.run(m, obligation=obligation, shape_list=[shapes()[m.shapes[0]]])
    assert out.hits > 0
    statuses = {e["status"] for e in report["obligations"] if e["id"] == obligation}
    assert "counterexample" in statuses, (m.name, out.failing)
    cex = next(e for e in report["obligations"] if e["id"] == obligation and e["status"] == "counterexample")
    validate(json.loads(json.dumps(cex["counterexample"])), "<mutant counterexample>")


def test_mutant_is_restored() -> None:
    import mergeproof.strategies.safety as safety

    m = mutants.BY_NAME["safety.drop_lane_end"]
    before = safety.conditions.__code__
    with mutants.applied(m):
        assert safety.conditions.__code__ is not before
    assert safety.conditions.__code__ is before and mutants.HIT not in vars(safety)
    # the unmutated reference keeps lane.end on the shape the mutant breaks
    report, _ = prove("reference", shape_list=[shapes()[0]], workers=1, obligation="lane.end")
    assert {e["status"] for e in report["obligations"]} == {"proved"}


# --------------------------------------------------------------------------------------
# (e) determinism


def _strip_seconds(obj):  # noqa: ANN001, ANN202
    if isinstance(obj, dict):
        return {k: _strip_seconds(v) for k, v in obj.items() if k != "seconds"}
    if isinstance(obj, list):
        return [_strip_seconds(v) for v in obj]
    return obj


def test_paper_proof_is_deterministic() -> None:
    a, _ = prove("paper", shape_list=[shapes()[1]], workers=1)
    b, _ = prove("paper", shape_list=[shapes()[1]], workers=1)
    ja = json.dumps(_strip_seconds(a), sort_keys=True)
    assert ja == json.dumps(_strip_seconds(b), sort_keys=True)
    assert a["summary"]["counterexample"] > 0


def test_corners_are_deterministic_for_a_seed() -> None:
    from mergeproof.verify.corners import corners, report

    def once(seed: int) -> str:
        # Spawned workers, as the CLI runs it: z3's answers within a resource limit depend
        # on the terms a process made before, so determinism is per fresh process.
        found = corners("paper", 2, seed, workers=2, shape_list=[shapes()[1], shapes()[3]])
        return json.dumps(_strip_seconds(report("paper", found, 0.0, Domain(), DEFAULT)), sort_keys=True)

    a = once(3)
    assert a == once(3)
    assert json.loads(a)["obligations"], "paper has counterexamples on this shape"


def test_a_shapes_corners_do_not_depend_on_what_the_worker_did_before() -> None:
    """Pool workers are handed shapes in whatever order they come free; each job starts
    in a fresh z3 context (``engine.fresh_context``), so a shape's counterexamples are
    the same whether or not its worker searched another shape first."""
    from mergeproof.verify.corners import corners_shape

    def job(i: int) -> tuple:
        return ("paper", shapes()[i], Domain(), DEFAULT, 2, 0, 10_000)

    def key(found: list[dict]) -> list:
        return [(f["obligation"], f["path"], sorted(f["values"].items())) for f in found]

    first = key(corners_shape(job(34)))  # without fresh contexts: differs after shape 33
    corners_shape(job(33))
    assert key(corners_shape(job(34))) == first
    assert first


def test_corners_prefer_states_that_plan_hands_to_p() -> None:
    """A counterexample marked ``selected`` is one where §3.2.1 picks the shape's p, so
    that ``plan`` itself — what a SUMO replay runs — takes the counterexample's path."""
    from mergeproof.verify.core.recheck import plan_takes
    from mergeproof.verify.corners import corners_shape

    found = corners_shape(("paper", shapes()[1], Domain(), DEFAULT, 2, 0, 10_000))
    chosen = [f for f in found if f["selected"] and f["obligation"] != "defined"]
    assert chosen
    for f in chosen:
        assert plan_takes("paper", f["shape"], f["values"], DEFAULT, f["path"]), f


# --------------------------------------------------------------------------------------
# (f) slow (``pytest -m slow``; ``make test`` runs them after the default tests)


@pytest.mark.slow
def test_reference_proved_on_every_shape() -> None:
    """The whole proof: every obligation of every path of all 99 shapes is ``proved``,
    every case id reference has is taken and has a witness (about 2 min on 2 cores)."""
    report, results = prove("reference", workers=2)
    assert len(results) == len(shapes()) == 99
    s = report["summary"]
    assert s["unknown"] == 0 and s["counterexample"] == 0 and s["proved"] == len(report["obligations"])
    vac = {e["path"][0] for e in report["obligations"] if e["id"] == "vacuity" and e["status"] == "proved"}
    assert set(REFERENCE_CASES) <= vac
    lc = {tuple(e["path"]) for e in report["obligations"] if e["id"] == "gap.lane_change"}
    assert len(lc) >= 10  # every lane-change path, not one shape's


@pytest.mark.slow
def test_every_controller_mutant_is_killed() -> None:
    """The mutation score of ``benchmarks/mutants.py``: every non-equivalent controller
    mutant is killed by the proof on its shapes, its mutated code reached (~2 min)."""
    survivors = []
    for m in mutants.CONTROLLER:
        if m.equivalent:
            continue
        out, _ = mutants.run(m)
        assert out.hits > 0, m.name
        if not out.killed:
            survivors.append(m.name)
    assert survivors == []


def _entry(ob: str, path: list[str], status: str = "proved") -> dict:
    return {"id": ob, "path": path, "status": status}


def test_merge_proved_needs_every_obligation_of_every_merging_path() -> None:
    ok = {"obligations": [_entry("gap.merge", ["gap.accept"]), _entry("speed", ["gap.accept"]),
                          _entry("gap.merge", ["lc.direct", "gap.ok"]), _entry("speed", ["fallback"]),
                          _entry("coverage", [])],
          "lemmas": [_entry("pair.cover", [])]}
    e = merge_proved(ok)
    assert e["id"] == "merge.proved" and e["status"] == "proved" and e["instances"] == 2
    bad = {**ok, "obligations": [*ok["obligations"], _entry("gap.continuous", ["gap.accept"], "unknown")]}
    assert merge_proved(bad)["status"] == "unknown"
    late = _entry("lane.end", ["lc.direct", "gap.ok"], "counterexample")
    ce = {**ok, "obligations": [*ok["obligations"], late]}
    assert merge_proved(ce)["status"] == "counterexample"
    assert merge_proved({**ok, "lemmas": [_entry("pair.cover", [], "unknown")]})["status"] == "unknown"
    # the fallback path does not merge: its findings do not count; no merging path at all is no proof
    fb = {**ok, "obligations": [*ok["obligations"], _entry("lane.end", ["fallback"], "counterexample")]}
    assert merge_proved(fb)["status"] == "proved"
    assert merge_proved({"obligations": [_entry("speed", ["fallback"])]})["status"] == "unknown"
