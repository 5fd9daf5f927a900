"""The content cache of ``mergeproof check`` (verify/cache.py): keys that change with
everything a unit depends on, atomic entries, damaged entries recomputed, real z3 and
SUMO units that come back equal, and a cached ``check`` that writes the same bytes."""

from __future__ import annotations

import json
import os
import pickle
import shutil
import subprocess
import sys
from fractions import Fraction
from pathlib import Path

import pytest
from mergeproof.scenarios.errors import InputError
from mergeproof.strategies.params import DEFAULT
from mergeproof.verify.cache import MAGIC, Cache, canon, code_files, controller_file, open_dir
from mergeproof.verify.core.domain import Domain, shapes

ROOT = Path(__file__).resolve().parent.parent
CORPUS = ROOT / "scenarios" / "corpus"


def _boom(job: object) -> object:
    raise AssertionError(f"recomputed {job!r}: the cache should have answered")


def _square(job: int) -> int:
    return job * job


def test_canon_is_the_same_in_every_process_whatever_the_hash_seed() -> None:
    code = ("from mergeproof.verify.cache import canon; from fractions import Fraction; "
            "print(canon(('x', frozenset({'gap.merge', 'speed', 'lane.end', 'defined'}), "
            "Fraction(1, 3), 0.1)))")
    outs = set()
    for seed in ("1", "2", "3"):
        env = {**os.environ, "PYTHONHASHSEED": seed, "PYTHONPATH": str(ROOT)}
        outs.add(subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                                check=True).stdout)
    assert len(outs) == 1


def test_canon_tells_apart_what_differs_and_refuses_what_has_no_stable_text() -> None:
    job = ("reference", shapes()[0], Domain(), DEFAULT)
    assert canon(job) == canon(("reference", shapes()[0], Domain(), DEFAULT))
    assert canon(job) != canon(("reference", shapes()[1], Domain(), DEFAULT))
    assert canon(Fraction(1, 3)) != canon(1 / 3) and canon((1,)) == canon([1]) and canon(1) != canon("1")
    with pytest.raises(TypeError):
        canon(object())


def test_an_entry_round_trips_and_a_disabled_cache_keeps_nothing(tmp_path: Path) -> None:
    c = Cache(tmp_path, "salt")
    k = c.key("unit", ("a", 1))
    assert c.load("unit", k) == (False, None)
    assert c.store("unit", k, {"x": (Fraction(1, 3), [1.5])})
    assert c.load("unit", k) == (True, {"x": (Fraction(1, 3), [1.5])})
    assert [p.name for p in (tmp_path / "unit").iterdir()] == [f"{k}.pickle"]  # no temp file left
    off = Cache(None, "salt")
    assert not off.store("unit", k, 1) and off.load("unit", k) == (False, None)
    assert off.get_or_compute("unit", 3, lambda: 9) == (9, False)


def test_keys_change_with_the_salt_the_kind_and_the_inputs() -> None:
    a, b = Cache(None, "code 1"), Cache(None, "code 2")
    assert len({a.key("u", 1), b.key("u", 1), a.key("v", 1), a.key("u", 2)}) == 4


@pytest.mark.parametrize("damage", ["flip", "truncate", "magic", "empty", "not a pickle"])
def test_a_damaged_entry_is_ignored_and_recomputed(tmp_path: Path, damage: str) -> None:
    c = Cache(tmp_path, "salt")
    k = c.key("unit", 7)
    c.store("unit", k, 49)
    f = tmp_path / "unit" / f"{k}.pickle"
    raw = f.read_bytes()
    if damage == "flip":
        raw = raw[:-1] + bytes([raw[-1] ^ 1])
    elif damage == "truncate":
        raw = raw[: len(raw) - 3]
    elif damage == "magic":
        raw = b"X" + raw[1:]
    elif damage == "empty":
        raw = b""
    else:  # a sound checksum over bytes that do not unpickle
        payload = b"\x80\x05garbage"
        import hashlib

        raw = MAGIC + hashlib.sha256(payload).hexdigest().encode() + b"\n" + payload
    f.write_bytes(raw)
    assert c.load("unit", k) == (False, None)
    assert c.wrap("unit", _square)(7) == 49  # recomputed ...
    assert c.wrap("unit", _boom)(7) == 49  # ... and written again


def test_a_cache_that_cannot_be_written_loses_no_result(tmp_path: Path, capsys: pytest.CaptureFixture[str]
                                                        ) -> None:
    (tmp_path / "unit").write_text("a file where the kind's folder should be")
    c = Cache(tmp_path, "salt")
    assert c.get_or_compute("unit", 3, lambda: 9) == (9, False)
    assert capsys.readouterr().err.count("\n") == 1


def test_a_wrapped_unit_pickles_for_a_process_pool_and_answers_from_the_cache(tmp_path: Path) -> None:
    unit = Cache(tmp_path, "salt").wrap("unit", _square)
    assert unit(4) == 16
    again = pickle.loads(pickle.dumps(unit))
    assert again(4) == 16 and Cache(tmp_path, "salt").wrap("unit", _boom)(4) == 16


def test_the_code_of_each_family(tmp_path: Path) -> None:
    proof = {p.relative_to(p.parent.parent).as_posix() for p in code_files("proof")}
    replay = {p.relative_to(p.parent.parent).as_posix() for p in code_files("replay")}
    assert {"core/engine.py", "core/rules.py", "verify/prove.py", "verify/corners.py"} <= proof
    assert not {"verify/cli.py", "verify/report_md.py", "verify/check.py"} & proof
    assert {"strategies/cases.py", "scenarios/replay_run.py"} <= proof & replay
    assert not any(p.startswith(("verify/", "core/")) for p in replay)
    with pytest.raises(ValueError):
        code_files("docs")


def test_a_user_controllers_module_file_is_part_of_the_key(tmp_path: Path, monkeypatch: pytest.MonkeyPatch
                                                            ) -> None:
    mod = tmp_path / "my_merger.py"
    mod.write_text("def plan(state):\n    return None\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    assert controller_file("my_merger:plan") == mod and controller_file("reference") is None
    salts = [Cache.for_code(None, "replay", ["sumo 1"], ["my_merger:plan"]).salt]
    mod.write_text("def plan(state):\n    return 1\n")
    salts.append(Cache.for_code(None, "replay", ["sumo 1"], ["my_merger:plan"]).salt)
    salts.append(Cache.for_code(None, "replay", ["sumo 2"], ["my_merger:plan"]).salt)
    salts.append(Cache.for_code(None, "replay", ["sumo 2"]).salt)
    assert len(set(salts)) == 4


def test_open_dir_refuses_a_path_that_cannot_be_a_directory(tmp_path: Path) -> None:
    f = tmp_path / "file"
    f.write_text("")
    with pytest.raises(InputError) as err:
        open_dir(str(f))
    assert err.value.field == "--cache" and err.value.file == str(f)
    assert open_dir(str(tmp_path / "a" / "b")) == (tmp_path / "a" / "b").absolute()
    assert open_dir(str(f), enabled=False) is None


def test_a_shape_proof_from_the_cache_equals_the_one_z3_made(tmp_path: Path) -> None:
    from mergeproof.verify.prove import prove_shape

    c = Cache.for_code(tmp_path, "proof", ["z3"])
    job = ("reference", shapes()[0], Domain(), DEFAULT, None, 10_000, None)
    fresh = c.wrap("prove_shape", prove_shape)(job)
    assert fresh.findings and all(f.status == "proved" for f in fresh.findings)
    assert c.wrap("prove_shape", _boom)(job) == fresh  # the same findings, timings included


@pytest.mark.sumo
def test_only_the_changed_scenario_is_replayed_and_cached_replays_equal_fresh_ones(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from mergeproof.scenarios.replay import replay_files
    from mergeproof.verify.check import replay_units

    files = []
    for name in ("adjust-p.json", "fallback.json"):
        shutil.copy(CORPUS / name, tmp_path / name)
        files.append(str(tmp_path / name))
    sims = Cache.for_code(tmp_path / "cache", "replay", ["sumo"])
    spent: list[float] = []
    cold = replay_units(sims, files, "reference", "t", spent)
    assert "from the cache" not in capsys.readouterr().err
    doc = json.loads(Path(files[1]).read_text())
    doc["description"] = doc.get("description", "") + " (edited)"
    Path(files[1]).write_text(json.dumps(doc))
    again: list[float] = []
    warm = replay_units(sims, files, "reference", "t", again)
    assert "t: 1 of 2 from the cache" in capsys.readouterr().err
    assert warm == cold and again[0] == spent[0] and len(again) == 2
    # Replayed one by one in a session of their own, or all in one: the same results.
    assert [{k: v for k, v in r.items()} for r in replay_files(files, "reference")] == cold


@pytest.mark.slow
@pytest.mark.sumo
def test_a_cached_check_writes_the_same_bytes_and_the_gate_reads_them(tmp_path: Path) -> None:
    (tmp_path / "scenarios" / "corpus").mkdir(parents=True)
    shutil.copy(CORPUS / "adjust-p.json", tmp_path / "scenarios" / "corpus")
    env = {**os.environ, "PYTHONPATH": str(ROOT)}

    def check(*extra: str) -> tuple[subprocess.CompletedProcess, dict[str, bytes]]:
        shutil.rmtree(tmp_path / "reports", ignore_errors=True)
        p = subprocess.run([sys.executable, "-m", "mergeproof", "check", "--shapes", "0-0", *extra],
                           cwd=tmp_path, env=env, capture_output=True, text=True, check=False)
        got = {f.relative_to(tmp_path).as_posix(): f.read_bytes() for f in (tmp_path / "reports").rglob("*")
               if f.is_file()}
        return p, got

    cold, a = check()
    warm, b = check()
    assert cold.returncode == warm.returncode == 1, cold.stderr[-2000:]  # a partial run falls short
    assert "Traceback" not in cold.stderr + warm.stderr
    assert a == b and cold.stdout == warm.stdout and "reports/verification.json" in a
    assert "from the cache" in warm.stderr and "from the cache" not in cold.stderr
    old = json.loads(a["reports/verification.json"])
    old["proof"]["obligations"].append({"id": "speed", "path": ["lc.nowhere"], "traffic": "constant",
                                        "status": "proved"})
    (tmp_path / "old.json").write_text(json.dumps(old))
    gate, _ = check("--baseline", "old.json")
    assert gate.stdout.splitlines()[-2:] == [
        "REGRESSION obligation speed on lc.nowhere (constant): proved -> absent",
        "baseline old.json: 1 changes: 1 regressions, 0 improvements, 0 other; the gate FAILS"]


def test_check_refuses_a_cache_that_cannot_be_a_directory(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                                          capsys: pytest.CaptureFixture[str]) -> None:
    from mergeproof.verify.cli import main

    monkeypatch.chdir(tmp_path)
    (tmp_path / "file").write_text("")
    assert main(["check", "--cache", "file"]) == 2
    out, err = capsys.readouterr()
    assert out == "" and err.startswith("mergeproof: error: file: --cache: ") and err.count("\n") == 1
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file"]  # no reports/ begun
