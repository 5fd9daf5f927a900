"""The shield's far-vehicle filter, proved (trusted core; part ``reach`` of ``shield``).

``strategies.shield.reach_gap`` lets a caller that monitors a follower f against every
vehicle ahead skip those farther than it: the experiment does, to keep the per-step
monitor cheap.  That is a safety-relevant rule, so it is proved, not only tested: for
every type pair, speeds in [0, v_max] and every command a ∈ [−b_f, A_f],

    g ≥ reach_gap(v_f)  ⇒  Inv(g, v_f, v_l) ∧ Safe_ρ(g, v_f, v_l, a),

so ``command_lane`` answers the same with or without such a vehicle.  One nlsat query
per type pair (fresh solver, fixed seed, rlimit); only unsat is ``proved``; a model is a
``counterexample`` once re-evaluated exactly by the shield's own formulas.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from fractions import Fraction

import z3
from mergeproof.strategies import shield as sh
from mergeproof.strategies.arith import Arith, ExactArith, Num
from mergeproof.strategies.params import DEFAULT, Params

from .symbolic import SymArith

RLIMIT = 20_000_000
Gap = Callable[[Arith, Params, str, Num], Num]


def _value(m: z3.ModelRef, v: z3.ArithRef) -> Fraction:
    r = m.eval(v, model_completion=True)
    return Fraction(r.numerator_as_long(), r.denominator_as_long())


def prove_reach(P: Params = DEFAULT, gap: Gap = sh.reach_gap) -> list[dict]:
    """One ``shield`` entry (part ``reach``) per (follower, leader) type pair."""
    out = []
    for f_type in P.types:
        for l_type in P.types:
            t0 = time.perf_counter()
            ar = SymArith([])
            g, vf, vl, a = z3.Reals("g v_f v_l a")
            ft, vmax = P.types[f_type], ar.num(P.v_max)
            s = z3.SolverFor("QF_NRA")
            s.set("rlimit", RLIMIT)
            s.set("random_seed", 0)
            s.add(0 <= vf, vf <= vmax, 0 <= vl, vl <= vmax, ar.num(-ft.decel) <= a, a <= ar.num(ft.accel),
                  g >= gap(ar, P, f_type, vf))
            s.add(z3.Not(z3.And(sh.inv(ar, P, f_type, l_type, g, vf, vl),
                                sh.safe_step(ar, P, f_type, l_type, g, vf, vl, a))))
            r = s.check()
            status, vals = ("proved", None) if r == z3.unsat else ("unknown", None)
            if r == z3.sat:
                m, ex = s.model(), ExactArith()
                x = {n: ex.num(_value(m, v)) for n, v in (("g", g), ("v_f", vf), ("v_l", vl), ("a", a))}
                far = ex.le(gap(ex, P, f_type, x["v_f"]), x["g"])
                ok = sh.inv(ex, P, f_type, l_type, x["g"], x["v_f"], x["v_l"]) and sh.safe_step(
                    ex, P, f_type, l_type, x["g"], x["v_f"], x["v_l"], x["a"])
                if far and not ok:
                    status, vals = "counterexample", {k: str(v.lo) for k, v in x.items()}
            out.append({"id": "shield", "detail": f"reach: {f_type} behind {l_type}", "traffic": "braking",
                        "status": status, "seconds": round(time.perf_counter() - t0, 3), "part": "reach",
                        "follower": f_type, "leader": l_type, "claims": ["reach"], "values": vals,
                        "note": ""})
    return out
