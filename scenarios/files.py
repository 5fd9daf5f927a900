"""Expanding command-line paths into the scenario files they name."""

from __future__ import annotations

import os
import stat
from pathlib import Path

from mergeproof.scenarios.errors import InputError

#: A scenario is a few kB; anything this big is not one (and would be read into memory whole).
MAX_BYTES = 16 * 2**20
#: Where the verbs write by default what is not this project's committed ``reports/``
#: (``corners``, ``fuzz``, and ``check`` and ``reproduce`` for another controller).
OUT_ROOT = Path("mergeproof-out")


def _kind(mode: int) -> str:
    for test, name in ((stat.S_ISDIR, "a directory"), (stat.S_ISFIFO, "a FIFO"),
                       (stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device"),
                       (stat.S_ISSOCK, "a socket")):
        if test(mode):
            return name
    return "not a regular file"


def read_text(path: str) -> str:
    """The UTF-8 text of the regular file ``path``.  A FIFO, a device or a directory is bad
    input, found without blocking: the file is opened non-blocking (a FIFO with no writer
    would otherwise hang the open, and /dev/zero the read) and its type read from the open
    descriptor, so nothing can swap it between the check and the read."""
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0))
    except OSError as exc:
        raise InputError(path, "<file>", f"cannot read: {exc.strerror or exc}") from None
    info = os.fstat(fd)
    if not stat.S_ISREG(info.st_mode) or info.st_size > MAX_BYTES:
        os.close(fd)
        if not stat.S_ISREG(info.st_mode):
            raise InputError(path, "<file>", f"must be a regular file, not {_kind(info.st_mode)}")
        raise InputError(path, "<file>", f"larger than {MAX_BYTES // 2**20} MiB: not a scenario file")
    with os.fdopen(fd, "rb") as fh:
        try:
            data = fh.read(MAX_BYTES + 1)
        except OSError as exc:
            raise InputError(path, "<file>", f"cannot read: {exc.strerror or exc}") from None
    if len(data) > MAX_BYTES:  # it grew since fstat
        raise InputError(path, "<file>", f"larger than {MAX_BYTES // 2**20} MiB: not a scenario file")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise InputError(path, "<file>", f"not UTF-8 text ({exc.reason} at byte {exc.start})") from None


def collect(paths: list[str]) -> list[str]:
    """Files as given, directories as their ``*.json`` files (recursively, sorted).

    Order follows the arguments; a file named twice is kept once. A missing path, or a
    directory without any ``*.json`` file, is bad input: replaying nothing would look
    like success.  So is anything that is not a regular file (a FIFO, a device, a broken
    link), named or met in a directory: it is reported, not read (a FIFO would block).
    """
    out: list[str] = []
    seen: set[Path] = set()
    for raw in paths:
        path = Path(raw)
        if path.is_dir():
            try:
                # a directory named *.json is walked into by rglob, not read
                found = sorted(p for p in path.rglob("*.json") if not p.is_dir())
            except OSError as exc:
                raise InputError(raw, "<file>", f"cannot list: {exc.strerror or exc}") from None
            if not found:
                raise InputError(raw, "<file>", "directory holds no *.json scenario files")
        elif path.exists():
            found = [path]
        else:
            raise InputError(raw, "<file>", "no such file or directory")
        for p in found:
            try:
                mode = p.stat().st_mode
            except OSError as exc:  # a broken or looping link
                raise InputError(str(p), "<file>", f"cannot read: {exc.strerror or exc}") from None
            if not stat.S_ISREG(mode):
                raise InputError(str(p), "<file>", f"must be a regular file, not {_kind(mode)}")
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
