"""The example controller ``examples/gap_merger.py`` end to end: ``prove`` finds its one
flaw (a leader slower than R, its closing speed forgotten) as a counterexample confirmed
exactly, everything else proved; the counterexample collides in SUMO under the example
and not under ``reference``; as a corpus file with ``expect`` it replays as expected; the
experiment runs it."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from mergeproof.scenarios.experiment import RunSpec, run
from mergeproof.scenarios.replay import replay_scenario
from mergeproof.scenarios.scenario import validate
from mergeproof.strategies.params import DEFAULT
from mergeproof.verify.cli import main
from mergeproof.verify.core.domain import for_controller
from mergeproof.verify.prove import prove

GM = "examples.gap_merger:CONTROLLER"
ROOT = Path(__file__).resolve().parents[1]
PATH = ["take_gap"]


@pytest.fixture(scope="module")
def report() -> dict:
    mp = pytest.MonkeyPatch()
    mp.syspath_prepend(str(ROOT))  # ``examples`` from the checkout's root, as ``python -m`` has it
    # R a CAV in every gap shape taken as early as Eq (15) allows: 9 of the 36 it meets.
    todo = [s for s in for_controller(GM) if s.R == "CAV" and not s.match]
    rep, _ = prove(GM, shape_list=todo, workers=1)
    yield rep
    mp.undo()


def entry(rep: dict, ob: str, path: list[str], traffic: str = "constant") -> dict:
    return next(e for e in rep["obligations"] if (e["id"], e["path"], e.get("traffic", traffic)) ==
                (ob, path, traffic))


def test_prove_finds_the_flaw_and_nothing_else(report: dict) -> None:
    assert report["controller"] == GM
    ce = entry(report, "gap.continuous", PATH)
    assert ce["status"] == "counterexample"
    leader = next(v for v in ce["counterexample"]["vehicles"] if v["id"] == "pm1")
    assert leader["v"] < DEFAULT.v_max - DEFAULT.speed_order  # the flaw: a leader slower than R's v*
    for e in report["obligations"]:
        if e["status"] != "proved":
            assert e["status"] == "counterexample" and e["path"] == PATH, e
            assert e["id"] in ("gap.continuous", "gap.merge"), e
            assert "pm1" in {v["id"] for v in e["counterexample"]["vehicles"]}, e
    for ob in ("speed", "lane.end", "actuation", "defined"):
        assert entry(report, ob, PATH)["status"] == "proved", ob
    assert entry(report, "gap.merge", PATH)["status"] == "proved"  # constant model: the merge itself holds
    assert all(e["status"] == "proved" for e in report["obligations"] if e["path"] == ["fallback"])


@pytest.mark.sumo
def test_the_counterexample_collides_in_sumo_and_replays_as_a_corpus_file(
        report: dict, tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.syspath_prepend(str(ROOT))
    doc = entry(report, "gap.continuous", PATH)["counterexample"]
    scn = validate(doc, "<counterexample>")
    res = replay_scenario(scn, GM)
    assert res["path"] == PATH and res["verdict"] == "collision"
    assert res["collisions"][0]["collider"] == "R"
    assert replay_scenario(scn, "reference")["verdict"] == "safe"
    corpus = tmp_path / "corpus"
    corpus.mkdir()
    text = json.dumps({**doc, "expect": {GM: "collision"}})
    (corpus / "slow-leader.json").write_text(text, encoding="utf-8")
    assert main(["replay", str(corpus), "--controller", GM]) == 0
    assert "(expected collision: ok)" in capsys.readouterr().out


@pytest.mark.sumo
def test_the_experiment_runs_it(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.syspath_prepend(str(ROOT))
    out = run(RunSpec(1000, 300, "preemptive", 1, 60.0, 60.0), controller=GM)
    ctl = out["control"]
    assert ctl["merged_paths"].get("take_gap", 0) > 0 and ctl["unplanned_merges"] == 0
