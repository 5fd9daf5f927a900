"""``mergeproof corners`` in the braking traffic model (SPEC §7): braking counterexamples
of ``paper`` are found, written with SPEC §4 ``actions`` and re-checked exactly on the
file; one replay in SUMO shows the danger.  Shape 45 (R, p, p−1 all CAVs) is searched in
well under a second."""

from __future__ import annotations

from fractions import Fraction
from pathlib import Path

import pytest
from mergeproof.scenarios.scenario import load, loads
from mergeproof.strategies.params import DEFAULT
from mergeproof.verify.core import recheck
from mergeproof.verify.core.domain import Domain, shapes
from mergeproof.verify.corners import corners_shape, report, script, select, write_scenarios
from mergeproof.verify.counterexample import braking_script, file_values, plan_keeps

SMALL = 45  # R=CAV p=CAV p-1=CAV: cav.ramp_adjust, p-1 outside the plan


@pytest.fixture(scope="module")
def written(tmp_path_factory: pytest.TempPathFactory) -> tuple[dict, list[Path]]:
    dom = Domain()
    found = corners_shape(("paper", shapes()[SMALL], dom, DEFAULT, 1, 0, 10_000))
    kept = script("paper", select(found, 1), dom, DEFAULT)
    rep = report("paper", kept, 0.0, dom, DEFAULT)
    return rep, write_scenarios(rep, tmp_path_factory.mktemp("corners"))


def braking_files(files: list[Path]) -> list[Path]:
    return [p for p in files if "-braking-" in p.name]


def test_braking_counterexamples_are_found_and_named_by_model(written) -> None:
    rep, files = written
    braking = [e for e in rep["obligations"] if e["traffic"] == "braking"]
    assert {e["id"] for e in braking} == {"gap.merge", "gap.continuous"}
    assert {e["traffic"] for e in rep["obligations"]} == {"constant", "braking"}
    assert rep["braking_scenarios"]["counterexamples"] == len(braking)
    assert rep["braking_scenarios"]["written"] == len(braking_files(files)) > 0
    names = [e["counterexample"]["name"] for e in rep["obligations"]]
    assert len(set(names)) == len(names)  # one model's file never overwrites the other's
    for e in braking:
        assert "-braking-" in e["counterexample"]["name"] and "braking traffic model" in \
            e["counterexample"]["description"]


def test_braking_file_scripts_the_leader_at_full_decel(written) -> None:
    rep, files = written
    for path in braking_files(files):
        scn = load(path)  # the scenario loader validates the actions (SPEC §4)
        (vid,) = scn.scripted
        veh = scn.vehicle(vid)
        (act,) = veh.actions
        decel = float(DEFAULT.types[veh.type].decel)
        assert act.accel == -decel and 0 <= act.t < scn.horizon and act.end <= scn.horizon
        e = next(e for e in rep["obligations"] if e["counterexample"]["name"] == scn.name)
        brake, _ = braking_script("paper", shapes()[SMALL], file_values(scn), Domain(), DEFAULT,
                                  tuple(e["path"]), e["id"], e["detail"])
        assert brake is not None and brake.leader == vid
        assert abs(act.t - float(brake.t)) < 1e-3  # from t*, where Room_rho fails exactly
        assert brake.speed - Fraction(decel) * Fraction(repr(act.duration)) <= 0  # to rest


def test_braking_file_is_rechecked_exactly(written) -> None:
    """On the file's own numbers: the braking violation is confirmed by the exact re-check,
    and plan() (scripted leader fixed) takes the counterexample's path without planning it."""
    rep, files = written
    for path in braking_files(files):
        scn = load(path)
        e = next(e for e in rep["obligations"] if e["counterexample"]["name"] == scn.name)
        (vid,) = scn.scripted
        vals = file_values(scn)
        v = recheck.violation("paper", shapes()[SMALL], vals, Domain(), DEFAULT, tuple(e["path"]), e["id"],
                              e["detail"], "braking")
        assert v.confirmed and v.margin is not None and v.margin > 0, v
        assert plan_keeps("paper", scn, tuple(e["path"]), vid, DEFAULT) is None
        # reference plans room (Ref-14): the same file is no braking counterexample of it
        assert plan_keeps("reference", scn, tuple(e["path"]), vid, DEFAULT) is not None


def test_a_planned_leader_is_reported_but_not_written(tmp_path: Path) -> None:
    """Shape 0 (R, p CAVs, nobody else): every braking pair has the planned p ahead."""
    dom = Domain()
    kept = script("paper", select(corners_shape(("paper", shapes()[0], dom, DEFAULT, 1, 0, 10_000)), 1),
                  dom, DEFAULT)
    rep = report("paper", kept, 0.0, dom, DEFAULT)
    braking = [e for e in rep["obligations"] if e["traffic"] == "braking"]
    assert braking and all(e["written"] is False and "is planned" in e["actions"] for e in braking)
    assert rep["braking_scenarios"]["leader_planned"] == len(braking)
    for e in braking:  # the proof result keeps its state, and says why there is no script
        assert "no action scenario written" in e["counterexample"]["description"]
        assert not any("actions" in v for v in e["counterexample"]["vehicles"])
    files = write_scenarios(rep, tmp_path)
    assert not braking_files(files) and len(files) == len(rep["obligations"]) - len(braking)


def test_a_rewritten_file_is_byte_identical(written, tmp_path: Path) -> None:
    rep, files = written
    for path in braking_files(files):
        assert loads(path.read_text(), str(path)).scripted == load(path).scripted != frozenset()
    again = write_scenarios(rep, tmp_path)
    assert [p.read_bytes() for p in braking_files(again)] == [p.read_bytes() for p in braking_files(files)]


@pytest.mark.sumo
def test_paper_replay_of_a_braking_file_is_not_safe(written) -> None:
    """paper follows its plan blind into the braking leader; reference refuses the plan."""
    from mergeproof.scenarios.replay import replay_files

    _, files = written
    path = next(p for p in braking_files(files) if "gap_continuous" in p.name)
    (paper,) = replay_files([str(path)], "paper")
    assert paper["verdict"] in ("collision", "gap_violation"), paper
    (ref,) = replay_files([str(path)], "reference")
    assert ref["verdict"] in ("safe", "no_merge") and not ref["collisions"], ref


@pytest.mark.parametrize("where", ["file", "under-file"])
def test_corners_out_checked_before_the_search(where: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    import mergeproof.verify.corners as mod
    from mergeproof.verify.cli import main

    def search(*_: object, **__: object) -> None:
        raise AssertionError("the search started")

    monkeypatch.setattr(mod, "corners", search)
    existing = tmp_path / "taken.json"
    existing.write_text("{}")
    out = existing if where == "file" else existing / "sub"
    assert main(["corners", "--out", str(out)]) == 2
    captured = capsys.readouterr()
    assert captured.out == "" and captured.err.count("\n") == 1
    assert captured.err.startswith(f"mergeproof: error: --out: {out}: ")
    assert existing.read_text() == "{}"


def test_corners_default_out_is_not_the_committed_reports(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                                          capsys: pytest.CaptureFixture[str]) -> None:
    from mergeproof.verify.cli import main

    monkeypatch.chdir(tmp_path)
    # Shape 45 (R, p, p-1 all CAVs) is searched in well under a second; --shapes: a partial run.
    assert main(["corners", "--controller", "paper", "--shapes", f"{SMALL}-{SMALL}", "--max", "1"]) == 1
    out = capsys.readouterr().out
    assert out.startswith(f"PARTIAL RUN: only shapes {SMALL}-{SMALL} ")
    assert "written to mergeproof-out/corners/paper/" in out
    files = sorted((tmp_path / "mergeproof-out" / "corners" / "paper").glob("*.json"))
    assert files and all(load(p).name == p.stem for p in files)
    assert not (tmp_path / "reports").exists()
