"""``--cross-check``: cvc5, from the SMT-LIB z3 exports, answers every query behind a
``proved`` of the shape proofs; a query cvc5 finds satisfiable is a disagreement."""

from __future__ import annotations

import argparse
from dataclasses import dataclass, field

import pytest
import z3
from mergeproof.strategies.params import DEFAULT
from mergeproof.verify.core.domain import Domain, shapes
from mergeproof.verify.crosscheck import (
    AGREES,
    DISAGREES,
    UNCHECKED,
    Instance,
    Recorder,
    ShapeCheck,
    attach,
    check_shape,
    cross_checked,
    cvc5_answer,
    smt2,
    summarise,
)

# cvc5's answers here are decided by its resource limit: the wall-clock guard is only a
# guard, set far above what these queries take so that a loaded machine changes nothing.
GUARD_MS = 120_000


def test_cvc5_answers_the_smt_lib_z3_exports() -> None:
    x, y = z3.Reals("R.x fb.q!1")
    dom = [x > 0]
    assert cvc5_answer(smt2(dom, [y * (x + 1) == x, y >= 1])) == "unsat"
    assert cvc5_answer(smt2(dom, [y * (x + 1) == x, y >= 0.5])) == "sat"


@dataclass
class Liar:
    """A solver that answers unsat to everything: what a z3 bug would look like."""

    domain: list[z3.BoolRef]
    consts: object = None
    asked: list[list[z3.BoolRef]] = field(default_factory=list)

    def check(self, fs: list[z3.BoolRef], short: bool = False, ms: int | None = None
              ) -> tuple[str, None]:
        self.asked.append(fs)
        return "unsat", None


def test_a_satisfiable_proved_query_is_a_disagreement_naming_the_obligation() -> None:
    x, t = z3.Reals("R.x t")
    rec = Recorder(Liar([x >= 0, x <= 10]))
    assert rec.check([t >= 0, x + t < 3])[0] == "unsat"  # passed on untouched
    assert rec.check([x > 20])[0] == "unsat"
    assert rec.check([x > 20])[0] == "unsat"  # the same set again: one text
    qs = rec.take()
    assert len(rec.texts) == 2 and qs == [0, 1] and rec.take() == []
    answers = [cvc5_answer(text) for text in rec.texts]
    assert answers == ["sat", "unsat"]
    inst = Instance("gap.merge", ("gap.ok",), "constant", "outer:R~p", qs)
    cc = summarise([ShapeCheck("R=CAV", [inst], answers)], "test", 1, 1, 0.0)
    (e,) = cc["obligations"]
    assert e["status"] == DISAGREES and e["sat"] == 1 and e["unsat"] == 1
    (d,) = cc["disagreements"]
    assert (d["id"], d["path"], d["traffic"], d["shape"]) == ("gap.merge", ["gap.ok"], "constant", "R=CAV")
    assert cc["summary"] == {AGREES: 0, DISAGREES: 1, UNCHECKED: 0}


def test_an_unanswered_query_is_counted_not_cross_checked() -> None:
    inst = Instance("speed", ("gap.ok",), "constant", "R", [0])
    cc = summarise([ShapeCheck("s", [inst], ["unknown"])], "test", 1, 1, 0.0)
    assert cc["obligations"][0]["status"] == UNCHECKED and cc["queries"]["unknown"] == 1
    assert not cc["disagreements"]


@pytest.fixture(scope="module")
def shape0() -> ShapeCheck:
    from mergeproof.verify.crosscheck import CVC5_RLIMIT

    return check_shape(("reference", shapes()[0], Domain(), DEFAULT, 10_000, CVC5_RLIMIT, GUARD_MS, None,
                        None))


def test_every_proved_query_of_a_shape_is_unsat_for_cvc5(shape0: ShapeCheck) -> None:
    assert len(shape0.instances) > 20 and len(shape0.answers) > 20
    assert all(inst.queries for inst in shape0.instances)  # each proved rests on some unsat
    assert shape0.answers == ["unsat"] * len(shape0.answers)


def test_the_recording_changes_no_status() -> None:
    from mergeproof.verify.prove import prove_shape

    job = ("reference", shapes()[1], Domain(), DEFAULT, None, 10_000, None)
    plain = [(f.obligation, f.path, f.traffic, f.detail, f.status) for f in prove_shape(job).findings]
    sc = check_shape(("reference", shapes()[1], Domain(), DEFAULT, 10_000, 1, 1, None, None))
    proved = [(f[0], f[1], f[2], f[3]) for f in plain if f[4] == "proved"]
    assert proved and proved == [(i.obligation, i.path, i.traffic, i.detail) for i in sc.instances]


def test_the_report_gets_a_cross_check_key_beside_the_spec_fields(shape0: ShapeCheck) -> None:
    # The wiring with a budget too small for most queries (cheap): every query is counted,
    # an instance with an unanswered one is not taken for agreement.
    report = {"controller": "reference", "obligations": []}
    assert attach(report, "reference", [shapes()[0]], rlimit=1, ms=1) == []
    cc = report["cross_check"]
    assert list(report) == ["controller", "obligations", "cross_check"]
    assert cc["solver"].startswith("cvc5") and not cc["disagreements"]
    assert sum(cc["queries"].values()) == len(shape0.answers) and cc["queries"]["unknown"] > 0
    assert UNCHECKED in {e["status"] for e in cc["obligations"]} <= {AGREES, UNCHECKED}
    assert all(e["status"] == AGREES or e["unknown"] for e in cc["obligations"])
    assert sum(e["instances"] for e in cc["obligations"]) == len(shape0.instances)
    assert cross_checked(argparse.Namespace(cross_check=False), {}, None) == []
