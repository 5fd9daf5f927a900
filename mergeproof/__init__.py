"""mergeproof: verification, corner-case search and SUMO replay of on-ramp merging controllers.

The one import name of the distribution.  Its parts live in the repository's top-level
folders and are mapped under it by ``pyproject.toml``: ``mergeproof.strategies`` (the
controllers, pure), ``mergeproof.scenarios`` (network, scenario files, libsumo replay,
experiment) and ``mergeproof.verify`` (SMT encoding, obligations, the CLI).
"""

from __future__ import annotations

import importlib.metadata
from pathlib import Path

# Run from a source checkout (no install, e.g. PYTHONPATH=<checkout>), the parts are this
# folder's siblings; an installed copy has them inside it and needs nothing here.
_root = Path(__file__).resolve().parent.parent
if not (Path(__file__).resolve().parent / "strategies").is_dir() and (_root / "strategies").is_dir():
    __path__.append(str(_root))  # noqa: F821 -- a package's __path__, set by the import system

try:
    __version__ = importlib.metadata.version("mergeproof")
except importlib.metadata.PackageNotFoundError:  # a source checkout that was never installed
    __version__ = "0+unknown"
