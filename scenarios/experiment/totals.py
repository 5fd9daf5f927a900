"""Total delay of one run (pure): the section delay of Eq (33)–(34) plus the insertion
delay SUMO reports as tripinfo ``departDelay``, and the demand left unserved.

Over the vehicles scheduled to depart in the measured window (t_sched ≥ warm-up), per
origin (mainline / ramp):

* ``measured``: vehicles through the whole measured section; ``delay`` is their mean
  Eq (33) delay (the row's ``*_delay``), ``insertion_delay`` their mean departDelay and
  ``total`` the mean of the sum, delay_i + departDelay_i;
* ``unfinished``: inserted but not through the section when the run stopped;
* ``unserved``: demanded but never inserted by the end (SUMO's pending vehicles), with
  ``unserved_wait`` their mean wait so far, t_stop − t_sched (a lower bound of their
  insertion delay);
* ``total_with_unserved``: a LOWER BOUND of the mean total delay over every scheduled
  vehicle: measured ones count delay_i + departDelay_i; unfinished ones departDelay_i plus,
  once past x_in at t_in, max(0, t_stop − t_in − t_min) (they leave the section after
  t_stop, so their Eq (33) delay is at least that); unserved ones t_stop − t_sched.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

ORIGINS = ("main", "ramp")


@dataclass(frozen=True)
class Outcome:
    """What one run demanded and what became of it, per vehicle id."""

    scheduled: dict[str, float]  # vehicles scheduled in the measured window -> t_sched (s)
    section_delay: dict[str, float]  # Eq (33) delay of the vehicles through the section (s)
    depart_delay: dict[str, float]  # tripinfo departDelay of every inserted vehicle (s)
    pending: frozenset[str]  # never inserted when the run stopped
    t_stop: float  # s: simulated time at the end of the run
    t_in: dict[str, float]  # instant each vehicle crossed x_in of its section (s)
    t_min: dict[str, float]  # Eq (34) free-flow time of each origin's section (s)


def _mean(xs: list[float]) -> float:
    return sum(xs) / len(xs) if xs else math.nan


def _still_in(d: Outcome, vid: str, o: str) -> float:
    """Lower bound of the Eq (33) delay of a vehicle still in its section at t_stop."""
    return max(0.0, d.t_stop - d.t_in[vid] - d.t_min[o]) if vid in d.t_in else 0.0


def total_delay(d: Outcome, origin_of: Callable[[str], str]) -> dict[str, dict[str, Any]]:
    """The module docstring's figures per origin (``origin_of(vid)`` → "main" / "ramp")."""
    out: dict[str, dict[str, Any]] = {}
    for o in ORIGINS:
        ids = sorted(v for v in d.scheduled if origin_of(v) == o)
        through = [v for v in ids if v in d.section_delay]
        unserved = [v for v in ids if v in d.pending]
        unfinished = [v for v in ids if v not in d.pending and v not in d.section_delay]
        dd = [d.depart_delay.get(v, 0.0) for v in through]
        sums = [d.section_delay[v] + d.depart_delay.get(v, 0.0) for v in through]
        waits = [d.t_stop - d.scheduled[v] for v in unserved]
        late = [d.depart_delay.get(v, 0.0) + _still_in(d, v, o) for v in unfinished]
        lb = sums + late + waits
        out[o] = {"measured": len(through), "delay": _mean([d.section_delay[v] for v in through]),
                  "insertion_delay": _mean(dd), "total": _mean(sums), "unfinished": len(unfinished),
                  "unserved": len(unserved), "unserved_wait": _mean(waits), "total_with_unserved": _mean(lb)}
    return out
