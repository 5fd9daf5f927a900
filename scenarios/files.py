"""Expanding command-line paths into the scenario files they name."""

from __future__ import annotations

import os
from pathlib import Path

from mergeproof.scenarios.errors import InputError


def collect(paths: list[str]) -> list[str]:
    """Files as given, directories as their ``*.json`` files (recursively, sorted).

    Order follows the arguments; a file named twice is kept once. A missing path, or a
    directory without any ``*.json`` file, is bad input: replaying nothing would look
    like success.
    """
    out: list[str] = []
    seen: set[Path] = set()
    for raw in paths:
        path = Path(raw)
        if path.is_dir():
            found = sorted(p for p in path.rglob("*.json") if p.is_file())
            if not found:
                raise InputError(raw, "<file>", "directory holds no *.json scenario files")
        elif path.exists():
            found = [path]
        else:
            raise InputError(raw, "<file>", "no such file or directory")
        for p in found:
            key = p.resolve()
            if key not in seen:
                seen.add(key)
                out.append(str(p))
    return out


def output_dir(raw: str, option: str = "--out") -> Path:
    """``raw`` as a directory that files can be written into, checked before any work is
    done so that a long search never ends in an unusable place.  Nothing is created here:
    a run that fails later leaves no empty directory behind."""
    path = Path(raw)
    if path.exists() and not path.is_dir():
        raise InputError(option, raw, "must be a directory, not an existing file")
    probe = path.absolute()
    while not probe.exists() and probe != probe.parent:  # the nearest existing ancestor
        probe = probe.parent
    if not probe.is_dir():
        raise InputError(option, raw, f"cannot create a directory under {probe} (not a directory)")
    if not os.access(probe, os.W_OK | os.X_OK):
        raise InputError(option, raw, f"{probe} is not writable")
    return path
