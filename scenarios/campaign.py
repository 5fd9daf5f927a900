"""Where the work units of a campaign run: here, in worker processes, or on a Dask cluster.

``campaign(workers, scheduler)`` opens a ``Campaign``: with one worker and no scheduler
every unit runs in this process (as a plain loop); with ``workers`` > 1 in a
``ProcessPoolExecutor`` of spawned processes (libsumo runs one simulation per process,
and z3's default context is per process too); with ``scheduler`` on the Dask cluster at
that address, through ``distributed.Client.get_executor()``, which is a
``concurrent.futures.Executor`` too, so one code path serves both.

Results never depend on where a unit ran: ``Campaign.map`` hands them back in input
order, and nothing a unit computes may depend on its worker (the callers choose units
whose results do not depend on how the work is split).  A unit's ``InputError`` reaches
the caller as itself (the CLI's one line, exit 2); a worker that dies is reported as one
``InputError`` naming the unit; an interrupt cancels what has not started and ends the
worker processes, so that nothing waits for them; and a worker whose parent was killed
(a signal runs no cleanup) exits on its own (``exit_with_parent``) instead of computing
on for nobody.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import threading
import time
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import BrokenExecutor, Executor, Future, ProcessPoolExecutor
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any, TypeVar

from mergeproof.scenarios.errors import InputError

T = TypeVar("T")
R = TypeVar("R")

# libsumo and z3's default context are per process, but a Dask worker may run several
# tasks at once on threads of one process: units of one process take turns.  (The lock
# stands for that process-wide state; it is not state of the campaign.)
_ONE_AT_A_TIME = threading.Lock()
CONNECT_S = 10  # how long to wait for a Dask scheduler to answer
#: Worker processes of each verb without ``--workers``: what each did before the flag.
DEFAULT_WORKERS = {"replay": 1, "fuzz": 1, "corners": 2, "reproduce": 2, "prove": 2, "check": 2}


PARENT_POLL_S = 1.0  # how often a worker looks whether its parent is still there


def exit_with_parent(parent: int) -> None:
    """Initializer of a worker process: it exits once ``parent`` is no longer its parent
    (killed, the worker re-parented).  A watcher thread, since a unit may sit in z3 or
    libsumo for minutes."""
    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(PARENT_POLL_S)
        os._exit(1)  # nobody reads the results: no cleanup to run

    threading.Thread(target=watch, name="exit-with-parent", daemon=True).start()


def run_unit(fn: Callable[[T], R], item: T) -> R:
    """One unit of work, alone in its process while it runs."""
    with _ONE_AT_A_TIME:
        return fn(item)


@dataclass(frozen=True)
class Campaign:
    """An executor (None: this process) and how many units it runs at once."""

    executor: Executor | None = None
    slots: int = 1

    def map(self, fn: Callable[[T], R], items: Iterable[T], label: Callable[[T], str] = str
            ) -> Iterator[R]:
        """``fn`` of each item, in input order; ``fn`` must be a module-level function
        (it is pickled by name) and its items and results picklable."""
        items = list(items)
        if self.executor is None:
            for item in items:
                yield fn(item)
            return
        futures = [self.executor.submit(run_unit, fn, item) for item in items]
        try:
            for item, fut in zip(items, futures, strict=True):
                yield result(fut, label(item))
        finally:
            for fut in futures:
                fut.cancel()


def result(fut: Future, what: str) -> Any:
    """A unit's result; a dead worker becomes one ``InputError`` naming the unit."""
    try:
        return fut.result()
    except BrokenExecutor as exc:
        raise InputError(what, "<worker>", f"a worker process died while running it ({exc})") from None
    except Exception as exc:
        # Dask's own name for a unit whose workers kept dying (distributed.scheduler.KilledWorker).
        if type(exc).__name__ == "KilledWorker":
            raise InputError(what, "<worker>", f"the Dask workers running it died ({exc})") from None
        raise


def split(items: list[T], parts: int) -> list[list[T]]:
    """``items`` in at most ``parts`` contiguous runs of near-equal length, in order."""
    parts = max(1, min(parts, len(items)))
    q, r = divmod(len(items), parts)
    out, i = [], 0
    for k in range(parts):
        n = q + (k < r)
        out.append(items[i:i + n])
        i += n
    return [c for c in out if c]


def _end_workers(pool: ProcessPoolExecutor) -> None:
    # Python 3.14 has terminate_workers(); before it the pool's processes are only in
    # its ``_processes`` (a worker inside libsumo or z3 does not see the interrupt soon).
    stop = getattr(pool, "terminate_workers", None)
    if stop is not None:
        stop()
        return
    for proc in list((getattr(pool, "_processes", None) or {}).values()):
        proc.terminate()
    pool.shutdown(wait=False, cancel_futures=True)


@contextmanager
def campaign(workers: int = 1, scheduler: str | None = None) -> Iterator[Campaign]:
    """The executor of ``--workers N`` / ``--scheduler ADDRESS`` (the scheduler wins)."""
    if scheduler:
        with dask_campaign(scheduler) as c:
            yield c
        return
    if workers <= 1:
        yield Campaign()
        return
    pool = ProcessPoolExecutor(workers, mp_context=mp.get_context("spawn"), initializer=exit_with_parent,
                               initargs=(os.getpid(),))
    try:
        yield Campaign(pool, workers)
    except BaseException:
        _end_workers(pool)
        raise
    pool.shutdown(wait=True)


@contextmanager
def dask_campaign(address: str) -> Iterator[Campaign]:
    """A ``Campaign`` on the Dask cluster whose scheduler is at ``address``."""
    try:
        from distributed import Client
    except ImportError:
        raise InputError("--scheduler", address, "needs the `distributed` package (pip install "
                         "'dask[distributed]')") from None
    try:
        client = Client(address, timeout=CONNECT_S)
    except (OSError, TimeoutError, ValueError) as exc:
        raise InputError("--scheduler", address, f"no Dask scheduler answers at this address ({exc})"
                         ) from None
    try:
        # Units of one process take turns (``run_unit``): a worker process is one slot.
        slots = max(1, len(client.nthreads()))
        yield Campaign(client.get_executor(pure=False), slots)
    finally:
        client.close()


__all__ = ["CONNECT_S", "DEFAULT_WORKERS", "Campaign", "campaign", "dask_campaign", "result", "run_unit",
           "split"]
