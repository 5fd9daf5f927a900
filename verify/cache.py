"""Results cached by content, so that an unchanged ``mergeproof check`` re-runs in seconds.

A ``Cache`` is a directory and a *salt*: the digest of everything a family of units
depends on besides its own inputs (the source of the code that computes it, the solver's
or SUMO's version, Python's).  A unit's key is the salt and a canonical text of its
inputs (``canon``: dataclasses, fractions, sets in a stable order), so the same inputs
under the same code find the same entry, and any change to either misses.  Entries are
pickles behind a magic line and their SHA-256, written to a temp file and moved into
place with ``os.replace``: a reader sees a whole entry or none, and an entry that is
truncated, altered or unreadable is ignored (and recomputed, then overwritten).

The directory is trusted like the source tree: an entry is unpickled, so whoever can
write the cache can run code in the next ``check`` (in CI, restore it only from the
project's own cache, as ``actions/cache`` does).
"""

from __future__ import annotations

import dataclasses
import enum
import hashlib
import importlib.util
import json
import os
import pickle
import sys
import tempfile
from collections.abc import Callable, Iterable
from fractions import Fraction
from pathlib import Path
from typing import Any

#: ``--cache`` default, relative to the working directory (like ``reports/``).
DEFAULT_DIR = Path(".mergeproof-cache")
MAGIC = b"mergeproof.cache/1\n"
#: Files of ``verify/`` that only present, compare or cache results: they compute no unit.
FAMILIES = ("proof", "replay")
PRESENTATION = frozenset({"cli.py", "check.py", "report_md.py", "baseline.py", "cache.py"})


def canon(obj: Any) -> str:
    """A canonical text of ``obj``: equal values give equal text in every process (sets
    are sorted, so string hashing's per-process seed does not reach a key)."""
    return json.dumps(_plain(obj), sort_keys=True, separators=(",", ":"))


def _plain(obj: Any) -> Any:
    if obj is None or isinstance(obj, bool | int | str):
        return obj
    if isinstance(obj, float):
        return {"float": obj.hex()}
    if isinstance(obj, Fraction):
        return {"Fraction": str(obj)}
    if isinstance(obj, enum.Enum):
        return {type(obj).__qualname__: obj.name}
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        fields = {f.name: _plain(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
        return {type(obj).__qualname__: fields}
    if isinstance(obj, dict):
        return {"dict": sorted(([canon(k), _plain(v)] for k, v in obj.items()), key=lambda kv: kv[0])}
    if isinstance(obj, set | frozenset):
        return {"set": sorted(canon(x) for x in obj)}
    if isinstance(obj, list | tuple):
        return [_plain(x) for x in obj]
    if isinstance(obj, bytes):
        return {"sha256": hashlib.sha256(obj).hexdigest()}
    if isinstance(obj, Path):
        return {"Path": obj.as_posix()}
    # A value without a stable text (an object's repr carries its address) must not
    # silently make a key that never hits, or worse, one that always does.
    raise TypeError(f"cache key: no canonical form for {type(obj).__name__}")


def source_files(folder: Path, skip: Iterable[str] = ()) -> list[Path]:
    """Every ``.py`` under ``folder`` (recursively), minus top-level files named in ``skip``."""
    skip = set(skip)
    return sorted(p for p in folder.rglob("*.py")
                  if "__pycache__" not in p.parts and not (p.parent == folder and p.name in skip))


def controller_file(controller: str) -> Path | None:
    """The module file of a user controller ``package.module:attr`` (None for a built-in
    controller id, or a module that cannot be found: naming it is the verb's job)."""
    module, sep, _ = controller.partition(":")
    if not sep:
        return None
    try:
        spec = importlib.util.find_spec(module)
    except (ImportError, ValueError):
        return None
    return Path(spec.origin) if spec is not None and spec.origin and spec.has_location else None


def package_folders() -> dict[str, Path]:
    """Where the parts of ``mergeproof`` live (a checkout's top-level folders, or the install)."""
    import mergeproof.scenarios
    import mergeproof.strategies
    import mergeproof.verify

    return {m.__name__.rsplit(".", 1)[1]: Path(m.__file__).resolve().parent
            for m in (mergeproof.strategies, mergeproof.scenarios, mergeproof.verify)}


def code_files(kind: str, controllers: Iterable[str] = ()) -> list[Path]:
    """The source a family of units depends on, and the module file of every user
    controller named: ``replay`` (SUMO work) ``strategies/`` and ``scenarios/``; ``proof``
    (z3 work) those and ``verify/`` without its presentation files -- the searches write
    and re-check their counterexamples through ``scenarios/`` (the scenario format, the
    replay's state), so a change there may change them too."""
    if kind not in FAMILIES:
        raise ValueError(f"unknown unit family {kind!r}")
    dirs = package_folders()
    files = source_files(dirs["strategies"]) + source_files(dirs["scenarios"])
    if kind == "proof":
        files += source_files(dirs["verify"], PRESENTATION)
    files += [f for f in map(controller_file, controllers) if f is not None]
    return files


def _relative(files: list[Path]) -> list[Path]:
    # Keys must not depend on where the checkout lies: name each file from its part's folder.
    roots = [d.parent for d in package_folders().values()]
    out = []
    for f in files:
        base = next((r for r in roots if f.is_relative_to(r)), f.parent)
        out.append(f.relative_to(base))
    return out


@dataclasses.dataclass(frozen=True)
class Cache:
    """A content-addressed store of one family of units.  ``root`` None: disabled (every
    ``load`` misses, every ``store`` is dropped), so callers need no second code path."""

    root: Path | None
    salt: str

    @classmethod
    def for_code(cls, root: Path | None, kind: str, versions: Iterable[str], controllers: Iterable[str] = ()
                 ) -> Cache:
        files = code_files(kind, controllers)
        h = hashlib.sha256()
        for rel, f in zip(_relative(files), files, strict=True):
            h.update(rel.as_posix().encode() + b"\0" + hashlib.sha256(f.read_bytes()).digest())
        for v in (kind, *versions, sys.version):
            h.update(b"\1" + v.encode())
        return cls(root, h.hexdigest())

    def key(self, kind: str, inputs: Any) -> str:
        return hashlib.sha256(f"{self.salt}\0{kind}\0{canon(inputs)}".encode()).hexdigest()

    def _file(self, kind: str, key: str) -> Path:
        assert self.root is not None
        return self.root / kind / f"{key}.pickle"

    def load(self, kind: str, key: str) -> tuple[bool, Any]:
        """(True, value) for a sound entry; (False, None) for none, or one that is damaged."""
        if self.root is None:
            return False, None
        try:
            raw = self._file(kind, key).read_bytes()
        except OSError:
            return False, None
        head, sep, payload = raw[len(MAGIC):].partition(b"\n")
        if not raw.startswith(MAGIC) or not sep or hashlib.sha256(payload).hexdigest().encode() != head:
            return False, None
        try:
            return True, pickle.loads(payload)
        except Exception:  # noqa: BLE001 -- any damage that passed the checksum is still a miss
            return False, None

    def store(self, kind: str, key: str, value: Any) -> bool:
        """Write the entry atomically; False (and a line on stderr) if the cache cannot take
        it: the result is still good, only the next run pays for it again."""
        if self.root is None:
            return False
        target = self._file(kind, key)
        payload = pickle.dumps(value, protocol=pickle.HIGHEST_PROTOCOL)
        blob = MAGIC + hashlib.sha256(payload).hexdigest().encode() + b"\n" + payload
        try:
            target.parent.mkdir(parents=True, exist_ok=True)
            fd, tmp = tempfile.mkstemp(dir=target.parent, prefix=f".{key[:16]}.", suffix=".tmp")
            try:
                with os.fdopen(fd, "wb") as fh:
                    fh.write(blob)
                os.replace(tmp, target)
            except BaseException:
                Path(tmp).unlink(missing_ok=True)
                raise
        except OSError as e:
            print(f"mergeproof: cache: cannot write {target}: {e.strerror}", file=sys.stderr)
            return False
        return True

    def get_or_compute(self, kind: str, inputs: Any, compute: Callable[[], Any]) -> tuple[Any, bool]:
        """The unit's value and whether it came from the cache."""
        key = self.key(kind, inputs)
        hit, value = self.load(kind, key)
        if hit:
            return value, True
        value = compute()
        self.store(kind, key, value)
        return value, False

    def wrap(self, kind: str, fn: Callable[[Any], Any]) -> Unit:
        """``fn`` (one job in, one result out) cached per job; picklable, so a process pool
        can run it and each worker reads and writes the cache itself."""
        return Unit(self, kind, fn)


@dataclasses.dataclass(frozen=True)
class Unit:
    """A job function behind a cache (``Cache.wrap``)."""

    cache: Cache
    kind: str
    fn: Callable[[Any], Any]

    def __call__(self, job: Any) -> Any:
        return self.cache.get_or_compute(self.kind, job, lambda: self.fn(job))[0]


def open_dir(path: str | None, enabled: bool = True) -> Path | None:
    """The cache directory of ``--cache`` / ``--no-cache``, created; None when disabled.
    A path that cannot be a directory is bad input (``InputError``), found before any work."""
    from mergeproof.scenarios.errors import InputError

    if not enabled:
        return None
    given = path or str(DEFAULT_DIR)
    # Absolute: the pool's workers read and write it too.
    root = Path(given).absolute()
    try:
        root.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise InputError(given, "--cache", f"must be a directory it can create ({e.strerror})") from None
    if not root.is_dir() or not os.access(root, os.W_OK | os.X_OK):
        raise InputError(given, "--cache", "must be a writable directory")
    return root
