"""``verify.progress``: a bar on a terminal, a few plain lines in a log."""

from __future__ import annotations

import io
import sys

import pytest
from mergeproof.verify.progress import stage


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_a_log_gets_a_line_each_tenth_and_at_the_end(capsys: pytest.CaptureFixture[str]) -> None:
    f = stage("proving shapes")
    for i in range(1, 100):
        f(i, 99)
    lines = capsys.readouterr().err.splitlines()
    assert len(lines) == 10 and "\r" not in "".join(lines)
    assert lines[0].startswith("  proving shapes: 10/99 (")
    assert lines[-1].startswith("  proving shapes: 99/99 (")


def test_a_terminal_gets_one_bar_redrawn_in_place(monkeypatch: pytest.MonkeyPatch) -> None:
    term = _Terminal()
    monkeypatch.setattr(sys, "stderr", term)
    f = stage("shapes", width=10)
    for i in range(1, 4):
        f(i, 3)
    out = term.getvalue()
    assert out.count("\r") == 3 and out.count("\n") == 1 and out.endswith("\n")
    assert "[##########] 3/3" in out
