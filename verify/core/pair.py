"""The pair lemma: what lets a proof about one plan cover a whole state (trusted core).

``reference``'s plan check decides every pair of vehicles that can share a lane by the
closed form ``strategies.kinematics.gaps_hold`` at the spacing
``strategies.safety.check_spacing``.  The pair lemma says that this check is sound, for
every trajectory shape the controller makes (1 to 3 constant-acceleration segments
each, with any numbers):

    gaps_hold(lead, follow, L, lo, hi, s) ∧ s ≥ S_safe ∧ lo ≤ t ≤ hi (hi = ∞ too)
        ⇒ x_lead(t) − L − x_follow(t) ≥ S_safe,

the positions read by ``verify.core.obligations.position_at`` (the obligations' own,
branch-free reading of a trajectory, not the closed form).  It is proved in three
z3 families whose conjunction gives it:

* ``pair.piece`` — on one window [c0, c1] of a piece pair, ``gap_ge`` ⇒ the gap of the
  two pieces is ≥ s at every t of the window (the quadratic's endpoints and vertex);
* ``pair.select`` — where t lies in piece k, ``position_at`` is piece k's position;
* ``pair.cover`` — every t ≥ 0 in [lo, hi] lies, for some piece pair, in both pieces
  and in that pair's window, which is then not ``empty``.

Given t: ``pair.cover`` names a piece pair whose window holds t and is not empty, so
``gaps_hold``'s conjunct for it yields ``gap_ge``; ``pair.piece`` gives the pieces' gap
≥ s ≥ S_safe at t; ``pair.select`` makes those the trajectories' positions.
``pair.premise`` checks s = check_spacing ≥ S_safe.
"""

from __future__ import annotations

import time
from fractions import Fraction

import z3

from strategies.kinematics import Piece, Trajectory, gap_ge, windows
from strategies.params import DEFAULT, Params
from strategies.safety import check_spacing

from .obligations import position_at
from .symbolic import SymArith

SEGMENTS = (1, 2, 3)  # constant; accel_for and fallback; ramp_profile (strategies.cases.Ctx)
RLIMIT = 20_000_000


def _status(s: z3.Solver) -> str:
    r = s.check()
    return "proved" if r == z3.unsat else "counterexample" if r == z3.sat else "unknown"


def _solver() -> z3.Solver:
    s = z3.SolverFor("QF_NRA")
    s.set("rlimit", RLIMIT)
    s.set("random_seed", 0)
    return s


def trajectory(name: str, n: int) -> tuple[Trajectory, list[z3.BoolRef]]:
    """A symbolic trajectory of n segments, and that its switch times are ordered."""
    x0, v0 = z3.Real(f"{name}.x0"), z3.Real(f"{name}.v0")
    ts = [z3.RealVal(0)] + [z3.Real(f"{name}.t{i}") for i in range(1, n)]
    segs = tuple((t, z3.Real(f"{name}.a{i}")) for i, t in enumerate(ts))
    return Trajectory(x0, v0, segs), [a <= b for a, b in zip(ts, ts[1:], strict=False)]


def in_piece(p: Piece, t: z3.ArithRef) -> z3.BoolRef:
    return z3.And(p.t0 <= t, t < p.t1) if p.t1 is not None else p.t0 <= t


def _entry(name: str, detail: str, s: z3.Solver, t0: float) -> dict:
    return {"id": name, "detail": detail, "status": _status(s), "seconds": round(time.perf_counter() - t0, 3)}


def piece_lemma(bounded: bool) -> dict:
    t0 = time.perf_counter()
    sar = SymArith([])
    pl = Piece(z3.Real("l.t0"), None, z3.Real("l.x"), z3.Real("l.v"), z3.Real("l.a"))
    pf = Piece(z3.Real("f.t0"), None, z3.Real("f.x"), z3.Real("f.v"), z3.Real("f.a"))
    L, s, c0, c1, t = (z3.Real(n) for n in ("L", "s", "c0", "c1", "t"))
    q = _solver()
    q.add(gap_ge(sar, pl, pf, L, c0, c1 if bounded else None, s), c0 <= t, *([t <= c1] if bounded else []))
    q.add(pl.position(sar, t) - L - pf.position(sar, t) < s)
    return _entry("pair.piece", f"one window, {'[c0, c1]' if bounded else '[c0, inf)'}", q, t0)


def select_lemma(n: int) -> list[dict]:
    out = []
    sar = SymArith([])
    traj, ordered = trajectory("v", n)
    t = z3.Real("t")
    for k, p in enumerate(traj.pieces(sar)):
        t0 = time.perf_counter()
        q = _solver()
        q.add(*ordered, in_piece(p, t), position_at(sar, traj, t) != p.position(sar, t))
        out.append(_entry("pair.select", f"{n} segments, piece {k}", q, t0))
    return out


def cover_lemma(n_lead: int, n_follow: int, bounded: bool) -> dict:
    t0 = time.perf_counter()
    sar = SymArith([])
    lead, hl = trajectory("l", n_lead)
    follow, hf = trajectory("f", n_follow)
    lo, hi, t = z3.Real("lo"), z3.Real("hi"), z3.Real("t")
    ws = windows(sar, lead, follow, lo, hi if bounded else None)
    inside = [z3.And(in_piece(pl, t), in_piece(pf, t), c0 <= t, *([t <= c1] if c1 is not None else []),
                     z3.Not(empty)) for pl, pf, c0, c1, empty in ws]
    q = _solver()
    q.add(*hl, *hf, lo >= 0, t >= lo, *([t <= hi] if bounded else []), z3.Not(z3.Or(*inside)))
    return _entry("pair.cover", f"lead {n_lead}, follow {n_follow} segments, "
                  f"{'[lo, hi]' if bounded else '[lo, inf)'}", q, t0)


class FractionArith:
    """Only what ``check_spacing`` needs: constants as exact rationals."""

    def num(self, x: int | Fraction | str) -> Fraction:
        return Fraction(x)


def premise(P: Params = DEFAULT) -> dict:
    """The lemma is used at the plan check's own spacing: it must not be below S_safe."""
    s = check_spacing(FractionArith(), P)
    return {"id": "pair.premise", "detail": f"check_spacing {float(s)} m >= S_safe {float(P.S_safe)} m",
            "status": "proved" if s >= P.S_safe else "counterexample", "seconds": 0.0}


def prove_all(P: Params = DEFAULT) -> list[dict]:
    """Every part of the lemma the controller's trajectory shapes need, and its premise."""
    out = [premise(P), piece_lemma(True), piece_lemma(False)]
    for n in SEGMENTS:
        out += select_lemma(n)
    out += [cover_lemma(nl, nf, b) for nl in SEGMENTS for nf in SEGMENTS for b in (True, False)]
    return out
