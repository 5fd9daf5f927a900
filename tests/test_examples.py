"""The example controller ``examples/gap_merger.py`` end to end: ``prove`` finds its one
flaw (a leader slower than R, its closing speed forgotten) as a counterexample confirmed
exactly, everything else proved; a corner case of the braking model collides in SUMO
under the example and not under ``reference``; as a corpus file with ``expect`` it replays as expected; the
experiment runs it."""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

import pytest
from mergeproof.scenarios.experiment import RunSpec, run
from mergeproof.scenarios.replay import replay_scenario
from mergeproof.scenarios.scenario import validate
from mergeproof.strategies.params import DEFAULT
from mergeproof.verify.cli import main
from mergeproof.verify.core.domain import Domain, for_controller, shapes
from mergeproof.verify.corners import corners
from mergeproof.verify.corners import report as corners_report
from mergeproof.verify.prove import prove

GM = "examples.gap_merger:CONTROLLER"
ROOT = Path(__file__).resolve().parents[1]
# As for a user's module: importable from where it lives (the CLI puts the current
# directory first; this module may run from anywhere).
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))
PATH = ["take_gap"]


# R a CAV in every gap shape taken as early as Eq (15) allows: 9 of the 36 it meets.
TODO = [s for s in for_controller(GM) if s.R == "CAV" and not s.match]


@pytest.fixture(scope="module")
def checkout() -> None:
    mp = pytest.MonkeyPatch()
    mp.syspath_prepend(str(ROOT))  # ``examples`` from the checkout's root, as ``python -m`` has it
    yield
    mp.undo()


@pytest.fixture(scope="module")
def report(checkout: None) -> dict:
    return prove(GM, shape_list=TODO, workers=1)[0]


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
def test_a_corner_case_collides_in_sumo_and_replays_as_a_corpus_file(
        checkout: None, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # The braking model's corner case: a slow truck ahead brakes to rest (SPEC §4 actions)
    # in front of a truck R that merged behind it at v*.
    shape = next(s for s in for_controller(GM) if (s.R, s.pm1, s.pp1, s.match) == ("CAT", "CAT", None, True))
    found = corners(GM, 1, 0, Domain(), workers=1, shape_list=[shape])
    rep = corners_report(GM, found, 0.0, Domain(), DEFAULT)
    doc = next(e["counterexample"] for e in rep["obligations"]
               if (e["id"], e["traffic"], e["written"]) == ("gap.continuous", "braking", True))
    assert doc["name"].startswith("examples_gap_merger-CONTROLLER-gap_continuous-braking-take_gap")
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
def test_check_gates_it_against_its_own_baseline(checkout: None, tmp_path: Path,
                                                 monkeypatch: pytest.MonkeyPatch,
                                                 capsys: pytest.CaptureFixture[str]) -> None:
    # One gap shape (a CAV leader, no follower), a one-file corpus: the README's `check`
    # with a baseline, small.  Its flaw is a shortfall of every run; against a baseline
    # that has it too the gate holds (exit 0), against one that claims more it fails.
    monkeypatch.chdir(tmp_path)
    (tmp_path / "corpus").mkdir()
    corpus_file = ROOT / "scenarios" / "corpus" / "fallback.json"
    (tmp_path / "corpus" / "fallback.json").write_bytes(corpus_file.read_bytes())
    shape = next(i for i, s in enumerate(shapes())
                 if (s.R, s.p, s.pm1, s.pp1, s.match) == ("CAV", None, "CAV", None, False))
    args = ["check", "--controller", GM, "--shapes", f"{shape}-{shape}", "--corpus", "corpus", "--no-cache"]
    assert main(args) == 1
    out = tmp_path / "mergeproof-out" / "check" / GM
    doc = json.loads((out / "verification.json").read_text())
    assert doc["controller"] == GM and not (tmp_path / "reports").exists()
    assert any(e["status"] == "counterexample" for e in doc["proof"]["obligations"])  # the flaw
    assert set(doc["replays"]["corpus"]) == {GM, "reference", "none"}
    assert "no_merge_on_corner_states" in doc["verdict"] and "corners-paper.md" not in os.listdir(out)
    base = tmp_path / "base.json"
    base.write_text(json.dumps(doc))
    capsys.readouterr()
    assert main([*args, "--baseline", str(base)]) == 0
    assert "0 regressions" in capsys.readouterr().out
    proved = next(e for e in doc["proof"]["obligations"] if e["status"] == "proved")
    proved["path"] = ["take_gap", "somewhere else"]  # the baseline proved one more obligation
    base.write_text(json.dumps(doc))
    assert main([*args, "--baseline", str(base)]) == 1
    assert "REGRESSION obligation" in capsys.readouterr().out


@pytest.mark.sumo
def test_the_experiment_runs_it(checkout: None) -> None:
    out = run(RunSpec(1000, 300, "preemptive", 1, 60.0, 60.0), controller=GM)
    ctl = out["control"]
    assert ctl["merged_paths"].get("take_gap", 0) > 0 and ctl["unplanned_merges"] == 0
