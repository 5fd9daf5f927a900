"""Progress of a long stage on stderr, for a person and for a log alike.

On a terminal a one-line bar redrawn in place; anywhere else (a CI log, a file) one
plain line each tenth of the stage and at its end, so that a log shows the run moving
without a ``\\r`` bar's garbage or a line per unit.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable


def stage(name: str, width: int = 30) -> Callable[..., None]:
    """A callback ``f(i, n, *_)``: unit ``i`` of ``n`` of stage ``name`` is done."""
    t0 = time.perf_counter()

    def f(i: int, n: int, *_: object) -> None:
        took = f"{time.perf_counter() - t0:.0f} s"
        if sys.stderr.isatty():
            done = "#" * (width * i // max(n, 1))
            print(f"\r  {name}: [{done:<{width}}] {i}/{n} {took}", end="" if i < n else "\n",
                  file=sys.stderr, flush=True)
        elif i == n or (10 * i) // n != (10 * (i - 1)) // n:
            print(f"  {name}: {i}/{n} ({took})", file=sys.stderr, flush=True)

    return f
