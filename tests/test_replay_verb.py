"""``mergeproof replay`` in a real process with real SUMO: the progress it shows on a
terminal (a pseudo-terminal) and the lines it leaves in a log."""

from __future__ import annotations

import os
import select
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

CORPUS_FILE = Path(__file__).resolve().parent.parent / "scenarios" / "corpus" / "lc-direct-gap-ok.json"
COPIES = 6  # one more than the progress threshold
DEADLINE = 300.0  # s: a hang fails the test instead of stalling the suite

pytestmark = pytest.mark.sumo


def _copies(tmp_path: Path) -> Path:
    for i in range(COPIES):
        shutil.copy(CORPUS_FILE, tmp_path / f"c{i}.json")
    return tmp_path


def _env() -> dict[str, str]:
    root = str(Path(__file__).resolve().parent.parent)
    old = os.environ.get("PYTHONPATH")
    return {**os.environ, "PYTHONPATH": root if not old else f"{root}{os.pathsep}{old}"}


def _read_all(fd: int, proc: subprocess.Popen[bytes]) -> bytes:
    """Everything written to the pty until the child has exited and closed it."""
    buf = b""
    t0 = time.monotonic()
    while time.monotonic() - t0 < DEADLINE:
        ready, _, _ = select.select([fd], [], [], 1.0)
        if ready:
            try:
                chunk = os.read(fd, 4096)
            except OSError:  # EIO: every slave end is closed
                break
            if not chunk:
                break
            buf += chunk
        elif proc.poll() is not None:
            break
    else:
        proc.kill()
        pytest.fail("replay did not finish")
    return buf


def test_replay_of_many_files_on_a_terminal_draws_a_bar(tmp_path: Path) -> None:
    folder = _copies(tmp_path)
    master, slave = os.openpty()
    try:
        proc = subprocess.Popen([sys.executable, "-m", "mergeproof", "replay", str(folder)],
                                stdout=subprocess.PIPE, stderr=slave, stdin=subprocess.DEVNULL, env=_env())
        os.close(slave)
        err = _read_all(master, proc).decode("utf-8", "replace")
        out = proc.communicate(timeout=DEADLINE)[0].decode()
    finally:
        os.close(master)
    assert proc.returncode == 0, err
    assert "Traceback" not in err
    assert f"] {COPIES}/{COPIES}" in err and "\r[" in err
    assert out.count("  safe  ") == COPIES


def test_replay_of_many_files_writes_one_plain_line_per_file_to_a_log(tmp_path: Path) -> None:
    folder = _copies(tmp_path)
    proc = subprocess.run([sys.executable, "-m", "mergeproof", "replay", str(folder)], capture_output=True,
                          text=True, timeout=DEADLINE, env=_env(), check=False)
    assert proc.returncode == 0, proc.stderr
    assert "\r" not in proc.stderr
    assert proc.stderr.splitlines() == [f"replay {i}/{COPIES} lc-direct-gap-ok safe" for i in range(1, 7)]


def test_a_file_name_that_is_not_utf8_is_printed_not_fatal(tmp_path: Path) -> None:
    name = os.fsdecode(b"\xff.json")  # a lone surrogate in Python's view of the name
    shutil.copy(CORPUS_FILE, tmp_path / name)
    env = {**_env(), "PYTHONIOENCODING": "utf-8"}  # stdout strict: the surrogate cannot be encoded
    proc = subprocess.run([sys.executable, "-m", "mergeproof", "replay", str(tmp_path)], capture_output=True,
                          timeout=DEADLINE, env=env, check=False)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.startswith(b"lc-direct-gap-ok  " + os.fsencode(tmp_path) + b"/\xff.json  safe  ")
