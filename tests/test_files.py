"""Paths given as scenarios: special files are refused without being read (a FIFO must not
hang the run), a directory walk refuses what is not a regular file, an output directory is
checked before any work."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from mergeproof.scenarios.errors import InputError
from mergeproof.scenarios.files import collect, output_dir, read_text
from mergeproof.scenarios.scenario import load

CORPUS_FILE = Path(__file__).resolve().parent.parent / "scenarios" / "corpus" / "lc-direct-gap-ok.json"


def _fifo(path: Path) -> Path:
    os.mkfifo(path)
    return path


@pytest.mark.parametrize("special", ["fifo", "/dev/zero", "/dev/null", "dir"])
def test_special_files_are_refused_without_reading(special: str, tmp_path: Path) -> None:
    path = {"fifo": str(_fifo(tmp_path / "f.json")) if special == "fifo" else "",
            "dir": str(tmp_path)}.get(special, special)
    for call in (read_text, load):
        with pytest.raises(InputError) as info:
            call(path)
        assert info.value.field == "<file>" and "must be a regular file, not " in info.value.rule
    if special != "dir":  # a directory argument is walked instead
        with pytest.raises(InputError, match="must be a regular file"):
            collect([path])


def test_a_fifo_in_a_directory_is_refused(tmp_path: Path) -> None:
    shutil.copy(CORPUS_FILE, tmp_path / "a.json")
    _fifo(tmp_path / "b.json")
    with pytest.raises(InputError) as info:
        collect([str(tmp_path)])
    assert info.value.file == str(tmp_path / "b.json") and "a FIFO" in info.value.rule


def test_a_broken_link_in_a_directory_is_refused(tmp_path: Path) -> None:
    shutil.copy(CORPUS_FILE, tmp_path / "a.json")
    (tmp_path / "b.json").symlink_to(tmp_path / "gone.json")
    with pytest.raises(InputError) as info:
        collect([str(tmp_path)])
    assert info.value.file == str(tmp_path / "b.json") and "cannot read" in info.value.rule


def test_a_directory_named_json_is_walked_not_read(tmp_path: Path) -> None:
    (tmp_path / "x.json").mkdir()
    shutil.copy(CORPUS_FILE, tmp_path / "x.json" / "a.json")
    assert collect([str(tmp_path)]) == [str(tmp_path / "x.json" / "a.json")]


def test_replay_of_a_fifo_does_not_hang(tmp_path: Path) -> None:
    fifo = _fifo(tmp_path / "f.json")
    root = str(Path(__file__).resolve().parent.parent)
    env = {**os.environ, "PYTHONPATH": root}
    proc = subprocess.run([sys.executable, "-m", "mergeproof", "replay", str(fifo)], capture_output=True,
                          text=True, timeout=60, env=env, check=False)
    assert proc.returncode == 2 and proc.stdout == ""
    assert proc.stderr == f"mergeproof: error: {fifo}: <file>: must be a regular file, not a FIFO\n"


def test_invalid_utf8_bytes(tmp_path: Path) -> None:
    path = tmp_path / "bad.json"
    text = json.dumps({"format": "mergeproof.scenario/1", "name": "NAME"})
    path.write_bytes(text.encode().replace(b"NAME", b"N\xc3\x28E"))
    with pytest.raises(InputError) as info:
        load(path)
    assert info.value.field == "<file>"
    assert "not UTF-8 text (invalid continuation byte at byte " in info.value.rule


def test_output_dir(tmp_path: Path) -> None:
    taken = tmp_path / "taken"
    taken.write_text("x")
    assert output_dir(str(tmp_path / "new" / "deeper")) == tmp_path / "new" / "deeper"
    assert not (tmp_path / "new").exists()  # nothing created before the work is done
    with pytest.raises(InputError, match="must be a directory, not an existing file"):
        output_dir(str(taken))
    with pytest.raises(InputError, match="not a directory"):
        output_dir(str(taken / "sub"))
