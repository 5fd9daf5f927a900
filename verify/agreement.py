"""Does SUMO take the decision the proofs are about?  Float against exact ``plan()``.

The replay and the experiment run the controller over floats; the proofs and the
re-check over exact rationals.  On seeded random whole states of the domain this
compares the two decisions (path and cooperative vehicle).  A disagreement is in the
unsafe direction when floats adopt a cooperative plan that the exact run does not.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import random
from dataclasses import dataclass
from fractions import Fraction as F

from mergeproof.scenarios.campaign import exit_with_parent
from mergeproof.strategies.arith import FLOAT, ExactArith, Undecided, Undefined
from mergeproof.strategies.controllers import plan
from mergeproof.strategies.domain import Domain, in_domain
from mergeproof.strategies.params import DEFAULT, Params
from mergeproof.strategies.state import MergeState, Vehicle


@dataclass
class Tally:
    states: int = 0  # drawn
    in_domain: int = 0
    disagree: int = 0
    unsafe: int = 0  # floats adopt a cooperative plan the exact run does not
    cooperative: int = 0  # exact decisions that are not fallback
    undecided: int = 0  # exact evaluation could not decide (never counted as agreement)

    def add(self, o: Tally) -> None:
        for k in vars(self):
            setattr(self, k, getattr(self, k) + getattr(o, k))

    def describe(self) -> dict:
        n = max(self.in_domain, 1)
        return {**vars(self), "disagreement_rate": round(self.disagree / n, 6),
                "unsafe_rate": round(self.unsafe / n, 6), "cooperation_rate": round(self.cooperative / n, 4)}


def random_state(rng: random.Random, P: Params = DEFAULT, dom: Domain | None = None) -> MergeState:
    """Up to 10 vehicles per lane across the control zone, 2-decimal numbers."""
    dom = dom or Domain()

    def cents(lo: F, hi: F) -> F:
        return F(round(rng.uniform(float(lo), float(hi)) * 100), 100)

    R = Vehicle("R", rng.choice(["CAV", "CAT"]), "ramp", cents(*dom.R_x), cents(*dom.R_v))
    lanes = {}
    for lane, types in (("outer", ["CAV", "CAT"]), ("inner", ["CAV"])):
        x, row = cents(dom.main_x[0], dom.main_x[0] + 300), []
        for i in range(rng.randint(0, 10)):
            t = rng.choice(types)
            if x > dom.main_x[1]:
                break
            row.append(Vehicle(f"{lane[0]}{i}", t, lane, x, cents(*dom.main_v)))
            x += P.types[t].length + P.S_safe + F(round(rng.expovariate(1 / 60) * 100), 100)
        lanes[lane] = tuple(row)
    return MergeState(R, lanes["outer"], lanes["inner"])


def _as(st: MergeState, num) -> MergeState:  # noqa: ANN001 - a number constructor
    def f(v: Vehicle) -> Vehicle:
        return Vehicle(v.id, v.vtype, v.lane, num(v.x), num(v.v))
    return MergeState(f(st.R), tuple(map(f, st.outer)), tuple(map(f, st.inner)), st.fixed)


def compare(job: tuple[int, int, Params]) -> Tally:
    """Tally ``n`` states of seed ``seed`` (one worker's share)."""
    seed, n, P = job
    rng, ex, t = random.Random(seed), ExactArith(), Tally()
    for _ in range(n):
        st = random_state(rng, P)
        t.states += 1
        if not in_domain(st, P):
            continue
        t.in_domain += 1
        pf = plan(_as(st, float), "reference", P, FLOAT)
        try:
            pe = plan(_as(st, ex.num), "reference", P, ex)
        except (Undecided, Undefined):
            t.undecided += 1
            t.disagree += 1
            t.unsafe += pf.path != ("fallback",)
            continue
        t.cooperative += pe.path != ("fallback",)
        if (pf.path, pf.coop) != (pe.path, pe.coop):
            t.disagree += 1
            t.unsafe += pf.path != ("fallback",)
    return t


def measure(n: int, seed: int = 0, workers: int = 2, P: Params = DEFAULT) -> Tally:
    """``n`` states in chunks of 500 (seeds seed*10**6 + k: the same tally for any workers)."""
    jobs = [(seed * 10**6 + k, min(500, n - k * 500), P) for k in range((n + 499) // 500)]
    total = Tally()
    if workers > 1 and len(jobs) > 1:
        with mp.get_context("spawn").Pool(workers, exit_with_parent, (os.getpid(),)) as pool:
            for t in pool.imap(compare, jobs):
                total.add(t)
    else:
        for j in jobs:
            total.add(compare(j))
    return total
