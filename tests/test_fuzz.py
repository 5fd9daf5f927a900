"""``mergeproof fuzz`` in the braking traffic model: its exact evaluation reports braking
violations with their model, re-checks them through the trusted core and writes them with
the same ``actions`` as ``corners`` (one function, ``counterexample.braking_scenario``)."""

from __future__ import annotations

import pytest
from mergeproof.scenarios.scenario import validate
from mergeproof.strategies.params import DEFAULT
from mergeproof.verify.core.domain import Domain, shapes
from mergeproof.verify.corners import corners_shape
from mergeproof.verify.fuzz import finding, violations

SMALL = 45


@pytest.fixture(scope="module")
def braking_state() -> dict:
    found = corners_shape(("paper", shapes()[SMALL], Domain(), DEFAULT, 1, 0, 10_000))
    return next(f for f in found if f["traffic"] == "braking" and f["scriptable"] and f["selected"])


def test_violations_report_both_models(braking_state) -> None:
    vs = violations("paper", shapes()[SMALL], braking_state["values"], Domain(), DEFAULT)
    braking = [v for v in vs if v.traffic == "braking"]
    assert braking and {v.traffic for v in vs} <= {"constant", "braking"}
    assert any(v.scriptable for v in braking)
    assert all(v.t is not None for v in braking)  # a timed check: the instant it fails at
    assert len({v.key for v in vs}) <= len(vs)


def test_a_braking_finding_is_written_with_the_corners_actions(braking_state) -> None:
    shape, values = shapes()[SMALL], braking_state["values"]
    v = next(v for v in violations("paper", shape, values, Domain(), DEFAULT)
             if v.traffic == "braking" and v.scriptable and v.obligation == braking_state["obligation"]
             and v.detail == braking_state["detail"])
    f = finding("paper", shape, values, v, Domain(), DEFAULT)
    assert f["confirmed"] and f["outcome"] == "written" and f["traffic"] == "braking"
    scn = validate(f["scenario"], "fuzz")
    assert "-braking-" in scn.name and len(scn.scripted) == 1
    (vid,) = scn.scripted
    (act,) = scn.vehicle(vid).actions
    assert act.accel == -float(DEFAULT.types[scn.vehicle(vid).type].decel)
    # the same state through corners gives the same script (one function writes both)
    from mergeproof.verify.counterexample import braking_scenario

    obj, outcome, _ = braking_scenario("paper", "x", "d", shape, values, Domain(), DEFAULT, v.path,
                                       v.obligation, v.detail)
    assert outcome == "written"
    scripts = [x.get("actions") for x in obj["vehicles"]]
    assert scripts == [x.get("actions") for x in f["scenario"]["vehicles"]]


def test_an_unconfirmed_violation_is_never_reported(braking_state) -> None:
    from dataclasses import replace

    shape, values = shapes()[SMALL], braking_state["values"]
    v = next(v for v in violations("paper", shape, values, Domain(), DEFAULT) if v.traffic == "braking")
    wrong = replace(v, path=("gap.ok",))  # not the path the exact run takes
    f = finding("paper", shape, values, wrong, Domain(), DEFAULT)
    assert not f["confirmed"] and f["scenario"] is None


def test_fuzz_writes_where_it_is_told_and_never_into_reports(tmp_path, monkeypatch, capsys) -> None:
    from mergeproof.verify.cli import main

    monkeypatch.chdir(tmp_path)
    # One example per round is enough for paper to fail somewhere (and quick).
    code = main(["fuzz", "--controller", "paper", "--examples", "1", "--out", "mine"])
    out = capsys.readouterr().out
    assert code == 1 and "written to mine/" in out
    assert any((tmp_path / "mine").glob("*.json"))
    assert main(["fuzz", "--controller", "paper", "--examples", "1"]) in (0, 1)
    assert "written to mergeproof-out/fuzz/paper/" in capsys.readouterr().out
    assert not (tmp_path / "reports").exists()


def test_fuzz_out_checked_before_the_search(tmp_path, monkeypatch, capsys) -> None:
    import mergeproof.verify.fuzz as mod
    from mergeproof.verify.cli import main

    monkeypatch.setattr(mod, "search", lambda *a, **k: pytest.fail("the search started"))
    taken = tmp_path / "taken"
    taken.write_text("x")
    assert main(["fuzz", "--out", str(taken)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith(f"mergeproof: error: --out: {taken}: ")
