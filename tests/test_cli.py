"""The CLI plumbing: help on every verb, usage errors, bad scenario files."""

from __future__ import annotations

import json
import subprocess
import sys
import types
from pathlib import Path

import pytest
from mergeproof.verify.cli import main

VERBS = ["check", "prove", "corners", "replay", "fuzz", "reproduce"]


@pytest.mark.parametrize("verb", VERBS)
def test_help_on_every_verb(verb: str, capsys: pytest.CaptureFixture[str]) -> None:
    assert main([verb, "--help"]) == 0
    out = capsys.readouterr().out
    assert f"mergeproof {verb}" in out


def test_top_level_help(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["--help"]) == 0
    out = capsys.readouterr().out
    for verb in VERBS:
        assert verb in out


def test_unknown_verb_exits_2(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["frobnicate"]) == 2
    assert "invalid choice" in capsys.readouterr().err


def test_no_verb_exits_2(capsys: pytest.CaptureFixture[str]) -> None:
    assert main([]) == 2


@pytest.mark.parametrize(
    "argv",
    [
        ["prove", "--controller", "oracle"],
        ["prove", "--controller", "none"],
        ["prove", "--case", "no.such.case"],
        ["corners", "--max", "0"],
        ["fuzz", "--examples", "many"],
        ["check", "--seed", "-1"],
        ["reproduce", "--seeds", "0"],
        ["replay"],
    ],
)
def test_bad_options_exit_2(argv: list[str], capsys: pytest.CaptureFixture[str]) -> None:
    assert main(argv) == 2
    assert capsys.readouterr().out == ""


def _bad_scenario(tmp_path: Path) -> Path:
    path = tmp_path / "bad.json"
    doc = {
        "format": "mergeproof.scenario/1",
        "name": "bad",
        "vehicles": [{"id": "R", "type": "CAT", "lane": "inner", "x": 0.0, "v": 10.0}],
    }
    path.write_text(json.dumps(doc))
    return path


def test_replay_malformed_file_exits_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = _bad_scenario(tmp_path)
    assert main(["replay", str(path)]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    lines = captured.err.splitlines()
    assert len(lines) == 1
    assert lines[0].startswith(f"mergeproof: error: {path}: ")
    assert 'id "R"' in lines[0] and "inner" in lines[0]


def test_replay_malformed_json_exits_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "broken.json"
    path.write_text("{not json")
    assert main(["replay", "--json", str(tmp_path)]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    assert captured.err.count("\n") == 1 and str(path) in captured.err and "<json>" in captured.err


def test_replay_missing_path_exits_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    missing = tmp_path / "nope.json"
    assert main(["replay", str(missing)]) == 2
    captured = capsys.readouterr()
    assert captured.out == "" and str(missing) in captured.err


def test_console_script_exit_code(tmp_path: Path) -> None:
    path = _bad_scenario(tmp_path)
    proc = subprocess.run(
        [sys.executable, "-m", "mergeproof", "replay", str(path)], capture_output=True, text=True, check=False
    )
    assert proc.returncode == 2
    assert proc.stdout == ""
    assert proc.stderr.count("\n") == 1 and str(path) in proc.stderr


def _good_scenario(tmp_path: Path, name: str, expect: dict[str, str] | None = None) -> Path:
    doc = {
        "format": "mergeproof.scenario/1",
        "name": name,
        "vehicles": [{"id": "R", "type": "CAV", "lane": "ramp", "x": -50.0, "v": 15.0}],
        "expect": expect or {},
    }
    path = tmp_path / f"{name}.json"
    path.write_text(json.dumps(doc))
    return path


def _fake_replay(monkeypatch: pytest.MonkeyPatch, verdicts: dict[str, str]) -> list[list[str]]:
    """Stand-in for scenarios.replay (another module's job) that returns SPEC §5 dicts."""
    from mergeproof.scenarios.scenario import load

    calls: list[list[str]] = []

    def replay_files(paths: list[str], controller: str, progress: object, pool: object = None
                     ) -> list[dict[str, object]]:
        calls.append(list(paths))
        out = []
        for p in paths:
            scn = load(p)
            out.append(
                {
                    "format": "mergeproof.replay/1",
                    "scenario": scn.name,
                    "controller": controller,
                    "sumo": "1.28.0",
                    "path": ["lc.direct", "gap.ok"],
                    "verdict": verdicts[scn.name],
                    "merged": True,
                    "merge_time": 9.3,
                    "merge_x": 121.4,
                    "min_gap": {"value": 1.3149, "time": 9.4, "leader": "o1", "follower": "R"},
                    "collisions": [],
                    "gap_violations": [],
                    "emergency_braking": [],
                    "decisions": [{"t": 0.0, "vehicle": "R", "path": ["lc.direct", "gap.ok"],
                                   "in_domain": True}],
                    "shield": [],
                    "plan_divergence_m": 0.004,
                    "expect": scn.expect.get(controller),
                    "source": p,
                }
            )
        return out

    module = types.ModuleType("mergeproof.scenarios.replay")
    module.replay_files = replay_files  # type: ignore[attr-defined]
    monkeypatch.setitem(sys.modules, "mergeproof.scenarios.replay", module)
    return calls


def test_replay_text_output_and_exit_codes(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    a = _good_scenario(tmp_path, "a")
    b = _good_scenario(tmp_path, "b", {"paper": "collision"})
    _fake_replay(monkeypatch, {"a": "safe", "b": "collision"})
    # b expects a collision for paper: the expectation decides, so this run holds.
    assert main(["replay", "--controller", "paper", str(a), str(b)]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out == [
        f"a  {a}  safe  min_gap=1.31m",
        "    path: lc.direct → gap.ok",
        f"b  {b}  collision  min_gap=1.31m  (expected collision: ok)",
        "    path: lc.direct → gap.ok",
        "summary: 2 files: 1 safe, 1 collision; expect met 1 of 1, 0 mismatches; 0 falling short",
    ]
    # For reference b has no expectation, so its collision falls short.
    assert main(["replay", str(tmp_path)]) == 1
    assert "b  " in capsys.readouterr().out


def test_replay_expectation_mismatch(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    a = _good_scenario(tmp_path, "a", {"reference": "gap_violation"})
    _fake_replay(monkeypatch, {"a": "safe"})
    assert main(["replay", str(a)]) == 1
    assert "(expected gap_violation: MISMATCH)" in capsys.readouterr().out


def test_replay_json_is_spec_keys_only(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    a = _good_scenario(tmp_path, "a")
    _fake_replay(monkeypatch, {"a": "safe"})
    assert main(["replay", "--json", str(a)]) == 0
    text = capsys.readouterr().out
    doc = json.loads(text)
    assert isinstance(doc, dict) and list(doc)[0] == "format" and list(doc)[-1] == "plan_divergence_m"
    assert "expect" not in doc and "source" not in doc
    assert doc["decisions"][0]["in_domain"] is True and doc["shield"] == []  # SPEC §5 (2026-12-16)
    assert text.endswith("}\n")
    # A directory may expand to several files: always a list.
    assert main(["replay", "--json", str(tmp_path)]) == 0
    assert isinstance(json.loads(capsys.readouterr().out), list)


def test_replay_validates_all_files_before_simulating(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    a = _good_scenario(tmp_path, "a")
    bad = _bad_scenario(tmp_path)
    calls = _fake_replay(monkeypatch, {"a": "safe"})
    assert main(["replay", str(a), str(bad)]) == 2
    assert calls == []
    assert capsys.readouterr().out == ""


def test_unwritten_verb_module(monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> None:
    # Simulate a verb whose module does not exist yet.
    monkeypatch.setitem(sys.modules, "mergeproof.verify.fuzz", None)
    assert main(["fuzz"]) == 2
    assert capsys.readouterr().err == "mergeproof: fuzz: not implemented yet\n"


def test_verb_dispatch_passes_args(monkeypatch: pytest.MonkeyPatch) -> None:
    seen: list[object] = []
    module = types.ModuleType("mergeproof.verify.corners")
    module.run = lambda args: seen.append(args) or 1  # type: ignore[attr-defined]
    monkeypatch.setitem(sys.modules, "mergeproof.verify.corners", module)
    assert main(["corners", "--max", "3", "--seed", "7", "--out", "x"]) == 1
    (args,) = seen
    assert (args.controller, args.max, args.seed, args.out, args.json) == ("reference", 3, 7, "x", False)


@pytest.mark.parametrize("spelling", ["a.json", "./a.json", "sub/../a.json", "ABS"])
def test_replay_json_one_file_argument_is_one_object_however_spelt(
    spelling: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    a = _good_scenario(tmp_path, "a")
    (tmp_path / "sub").mkdir()
    monkeypatch.chdir(tmp_path)
    _fake_replay(monkeypatch, {"a": "safe"})
    assert main(["replay", "--json", str(a) if spelling == "ABS" else spelling]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert isinstance(doc, dict) and doc["scenario"] == "a"


@pytest.mark.parametrize("argv", [["."], ["./"], ["a.json", "a.json"], ["a.json", "./a.json"]])
def test_replay_json_directory_or_several_arguments_is_a_list(
    argv: list[str], tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    _good_scenario(tmp_path, "a")  # a directory holding one file: still a list
    monkeypatch.chdir(tmp_path)
    _fake_replay(monkeypatch, {"a": "safe"})
    assert main(["replay", "--json", *argv]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert isinstance(doc, list) and [d["scenario"] for d in doc] == ["a"]


def test_version(capsys: pytest.CaptureFixture[str]) -> None:
    import mergeproof

    assert main(["--version"]) == 0
    out = capsys.readouterr().out
    assert out == f"mergeproof {mergeproof.__version__}\n" and out.count(".") >= 2


HELP_DEFAULTS = {
    "check": ["--seed", "default: 0", "--shapes", "default: all"],
    "prove": ["default: reference", "default: every case", "default: every obligation", "default: all"],
    "corners": ["default: reference", "default: mergeproof-out/corners/CONTROLLER", "default: 3",
                "default: 0", "default: all"],
    "replay": ["default: reference"],
    "fuzz": ["default: reference", "default: 300", "default: 0", "default: mergeproof-out/fuzz/CONTROLLER"],
    "reproduce": ["default: 3, 1 with --quick", "default: 0.2"],
}


@pytest.mark.parametrize("verb", VERBS)
def test_help_lists_every_valid_id_and_every_default(
    verb: str, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    from mergeproof.strategies.cases import CASE_IDS
    from mergeproof.verify.cli import CONTROLLERS, PLANNING_CONTROLLERS
    from mergeproof.verify.core.obligations import OBLIGATIONS

    monkeypatch.setenv("COLUMNS", "2000")  # argparse wraps at hyphens too
    assert main([verb, "--help"]) == 0
    text = " ".join(capsys.readouterr().out.split())
    for expected in HELP_DEFAULTS[verb]:
        assert expected in text, expected
    if verb in ("prove", "corners", "fuzz"):
        ids = ", ".join(PLANNING_CONTROLLERS)
        assert f"controller: {ids} or package.module:attr (default: reference)" in text
    if verb == "replay":
        assert f"controller: {', '.join(CONTROLLERS)} or package.module:attr (default: reference)" in text
    if verb == "prove":
        assert ", ".join(CASE_IDS) in text and ", ".join(OBLIGATIONS) in text


@pytest.mark.parametrize(
    ("argv", "option"),
    [
        (["prove", "--case", "fallback", "--obligation", "gap.merge"], "--obligation"),
        (["prove", "--case", "gap.accept", "--controller", "paper"], "--case"),
        (["prove", "--shapes", "0-500"], "--shapes"),
        (["corners", "--shapes", "63-98", "--controller", "paper"], "--shapes"),
        (["corners", "--shapes", "99"], "--shapes"),
        (["check", "--shapes", "120-130"], "--shapes"),
    ],
)
def test_a_filter_that_selects_nothing_exits_2_before_any_work(
    argv: list[str], option: str, monkeypatch: pytest.MonkeyPatch, tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    import mergeproof.verify.check as check
    import mergeproof.verify.corners as corners
    import mergeproof.verify.prove as prove

    def work(*_: object, **__: object) -> None:
        raise AssertionError("work started")

    for module, name in ((prove, "prove"), (corners, "corners"), (check, "prove")):
        monkeypatch.setattr(module, name, work)
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    captured = capsys.readouterr()
    assert captured.out == "" and captured.err.count("\n") == 1
    assert captured.err.startswith(f"mergeproof: error: {option}: ")
    assert not any(tmp_path.iterdir())  # nothing written


def test_replay_bad_file_in_a_directory_after_good_ones(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    for name in ("a", "b"):
        _good_scenario(tmp_path, name)
    bad = tmp_path / "z.json"  # sorted last: every file is validated before any is simulated
    bad.write_text(json.dumps({"format": "mergeproof.scenario/1", "name": "z", "vehicles": [
        {"id": "R 1", "type": "CAV", "lane": "ramp", "x": -50.0, "v": 15.0}]}))
    calls = _fake_replay(monkeypatch, {"a": "safe", "b": "safe"})
    assert main(["replay", str(tmp_path)]) == 2
    captured = capsys.readouterr()
    assert calls == [] and captured.out == ""
    assert captured.err == (f'mergeproof: error: {bad}: vehicles[0].id: contains " ", which SUMO does not '
                            "accept in a vehicle id (no spaces, control characters or any of |\\'\";,<>&)\n")
