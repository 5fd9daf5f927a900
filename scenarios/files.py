"""Expanding command-line paths into the scenario files they name."""

from __future__ import annotations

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
