"""The executor of a verb: ``--workers N`` and ``--scheduler ADDRESS`` (``scenarios.campaign``).

Each verb keeps its own default when ``--workers`` is not given (``replay`` and
``fuzz`` run in this process, ``corners`` and ``reproduce`` on two processes, as before
the flags existed), so that a run without the flags does what it always did.
"""

from __future__ import annotations

import argparse
from collections.abc import Iterator
from contextlib import contextmanager

from mergeproof.scenarios.campaign import DEFAULT_WORKERS, Campaign, campaign


def workers_of(args: argparse.Namespace, verb: str) -> int:
    """``--workers`` if given, else the verb's default."""
    n = getattr(args, "workers", None)
    return int(n) if n is not None else DEFAULT_WORKERS.get(verb, 1)


@contextmanager
def from_args(args: argparse.Namespace, verb: str) -> Iterator[Campaign]:
    """The verb's ``Campaign``: a Dask cluster if ``--scheduler``, else local processes."""
    with campaign(workers_of(args, verb), getattr(args, "scheduler", None)) as c:
        yield c


__all__ = ["DEFAULT_WORKERS", "from_args", "workers_of"]
