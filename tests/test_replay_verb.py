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


# The text report (issue 11, "scenarios you can look at"), from real replays in-process.

FALLBACK_FILE = CORPUS_FILE.parent / "fallback.json"  # reference: fallback, then ramp.adjust at 1 s


def _main(argv: list[str]) -> int:
    from mergeproof.verify.cli import main

    return main(argv)


def _short_horizon(tmp_path: Path) -> Path:
    """fallback.json cut at 3 s: R has its plan from t = 1 s but merges only at 8.8 s."""
    import json

    doc = json.loads(FALLBACK_FILE.read_text())
    doc.update(name="fallback-short", horizon=3.0)
    doc.pop("expect", None)
    path = tmp_path / "short.json"
    path.write_text(json.dumps(doc))
    return path


def test_text_names_the_first_collision_and_violation_and_ends_in_a_summary(
    capsys: pytest.CaptureFixture[str],
) -> None:
    assert _main(["replay", "--controller", "paper", str(CORPUS_FILE)]) == 0  # expects its collision
    out = capsys.readouterr().out.splitlines()
    assert out[0].startswith("lc-direct-gap-ok  ") and "(expected collision: ok)" in out[0]
    assert "    path: lc.direct → gap.ok" in out
    assert "    first collision: qp1 into p at t = 8.30 s, inner lane at x = 58.6 m" in out
    assert any(ln.startswith("    first gap violation: qp1 behind p from t = 7.60 s, inner lane at x = ")
               for ln in out)
    assert out[-1] == "summary: 1 file: 1 collision; expect met 1 of 1, 0 mismatches; 0 falling short"


def test_text_says_why_r_did_not_merge_and_explain_lists_every_decision(
    tmp_path: Path, capsys: pytest.CaptureFixture[str],
) -> None:
    import json

    short = _short_horizon(tmp_path)
    assert _main(["replay", "--json", str(short)]) == 1
    decisions = json.loads(capsys.readouterr().out)["decisions"]
    assert [d["path"] for d in decisions] == [["fallback"], ["ramp.adjust"]]
    assert _main(["replay", "--explain", str(short)]) == 1
    out = capsys.readouterr().out.splitlines()
    reason = next(ln for ln in out if ln.startswith("    no merge: "))
    assert "the last plan merges at t = 8.79 s, after the horizon (3 s)" in reason
    assert "at the horizon it is in the ramp lane at x = " in reason
    trace = out[out.index("    decisions (2):") + 1:][:2]
    assert trace[0].startswith("      t = 0.00 s  R  fallback  (no adoptable plan")
    assert trace[1].startswith("      t = 1.00 s  R  ramp.adjust  (cooperative vehicle ")
    assert out[-1].endswith("1 falling short")
    # Uncontrolled, nobody decides: the reason says so.
    assert _main(["replay", "--controller", "none", str(short)]) == 1
    assert "no controller decides" in capsys.readouterr().out


def test_export_and_plot_from_the_command_line_keep_json_clean(
    tmp_path: Path, capsys: pytest.CaptureFixture[str],
) -> None:
    import json

    out_dir, png = tmp_path / "view", tmp_path / "view" / "run.png"
    assert _main(["replay", "--json", "--export", str(out_dir), "--plot", str(png), str(CORPUS_FILE)]) == 0
    captured = capsys.readouterr()
    assert json.loads(captured.out)["verdict"] == "safe"  # stdout is the SPEC object alone
    assert f"exported {CORPUS_FILE}" in captured.err and f"plotted {CORPUS_FILE}" in captured.err
    assert (out_dir / "lc-direct-gap-ok.sumocfg").is_file() and (out_dir / "README.txt").is_file()
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_bad_view_targets_exit_2_before_anything_is_simulated(
    tmp_path: Path, capsys: pytest.CaptureFixture[str],
) -> None:
    taken = tmp_path / "taken"
    taken.write_text("")
    assert _main(["replay", "--export", str(taken), str(CORPUS_FILE)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"{taken}: --export: must be a directory" in err
    assert _main(["replay", "--plot", str(tmp_path / "x.jpg"), str(CORPUS_FILE)]) == 2
    assert "--plot: must end in .png" in capsys.readouterr().err
    twin = tmp_path / "twin.json"
    twin.write_text(CORPUS_FILE.read_text())
    assert _main(["replay", "--plot", str(tmp_path / "p.png"), str(CORPUS_FILE), str(twin)]) == 2
    assert "names must differ" in capsys.readouterr().err
    assert not list(tmp_path.glob("*.png")) and not (tmp_path / "p-lc-direct-gap-ok.png").exists()
