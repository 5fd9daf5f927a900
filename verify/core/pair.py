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

The braking model's plan check (``strategies.shield.rooms_hold``, over the same windows)
has the same lemma with Room_ρ in place of the gap, for each type pair (f behind l):

    rooms_hold(lead, follow, L_l, lo, hi, f, l, s) ∧ s ≥ S_safe ∧ lo ≤ t ≤ hi
        ⇒ Room_ρ(g(t), v_f(t), v_l(t); A_f)   (``strategies.shield.room_ok`` at S_safe),

from ``room.piece`` (``room_ge`` on one window ⇒ Room_ρ at each of its instants, the
pieces' own motion), ``pair.select`` and ``room.select`` (``speed_at`` is piece k's speed
in piece k) and ``pair.cover``.  Room_ρ ⇒ Safe_ρ for every command up to A_f is the
``room`` part of the ``shield`` proof.
"""

from __future__ import annotations

import time
from fractions import Fraction

import z3
from mergeproof.strategies.kinematics import MAX_SEGMENTS, Piece, Trajectory, gap_ge, windows
from mergeproof.strategies.params import DEFAULT, Params
from mergeproof.strategies.safety import check_spacing
from mergeproof.strategies.shield import room_coeffs, room_distance, room_ge, room_ok

from .obligations import position_at, speed_at
from .shield import Claim, Lemma, discharge, quad_fact
from .symbolic import SymArith

# constant; accel_for, braking to rest; ramp_profile; fallback (speed up, cruise, brake, rest)
SEGMENTS = tuple(range(1, MAX_SEGMENTS + 1))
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


def room_piece_lemma(f_type: str, l_type: str, bounded: bool, P: Params = DEFAULT) -> dict:
    """``room_ge`` on one window at spacing s ≥ S_safe ∧ t in it ⇒ Room_ρ(A_f) at t, at
    S_safe.  Asked whole it stalls nlsat, so in the shield proof's style
    (``verify.core.shield``): the closed form for variables (``quad_fact``), its two
    syntactic instances, the identity of the quadratics with g(t) − s and
    g(t) − s − D_ρ(v_f(t), v_l(t)), and a linear composition over those terms as variables."""
    t0 = time.perf_counter()
    sar = SymArith([])
    pl = Piece(z3.Real("l.t0"), None, z3.Real("l.x"), z3.Real("l.v"), z3.Real("l.a"))
    pf = Piece(z3.Real("f.t0"), None, z3.Real("f.x"), z3.Real("f.v"), z3.Real("f.a"))
    sp, lo, hi, t = (z3.Real(n) for n in ("s", "lo", "hi", "t"))
    G, VF, VL = z3.Reals("g_t v_f_t v_l_t")
    L, S = sar.num(P.types[l_type].length), sar.num(P.S_safe)
    d = hi - lo if bounded else None
    tau = t - lo
    defs = (G == pl.position(sar, t) - L - pf.position(sar, t), VF == pf.speed(sar, t),
            VL == pl.speed(sar, t))
    gq, hq = room_coeffs(sar, P, pl, pf, L, lo, f_type, l_type, None, sp)
    room_d = room_distance(sar, P, f_type, l_type, VF, VL)
    c0, c1, c2, dd, tt = z3.Reals("c0 c1 c2 dd tt")
    generic = Lemma("closed form", (), quad_fact(sar, (c0, c1, c2), dd if bounded else None, tt))
    rest = ((tt, tau),) + (((dd, d),) if bounded else ())
    insts = tuple(Lemma(f"closed form at t ({w})", (), quad_fact(sar, q, d, tau), (),
                        (generic, tuple(zip((c0, c1, c2), q, strict=True)) + rest)) for w, q in (("gap", gq),
                                                                                               ("room", hq)))
    ident = Lemma("quadratics at t", defs, z3.And(gq[0] + gq[1] * tau + gq[2] * tau * tau == G - sp,
                                                  hq[0] + hq[1] * tau + hq[2] * tau * tau == G - sp - room_d))
    hyps = (room_ge(sar, P, pl, pf, L, lo, hi if bounded else None, f_type, l_type, None, sp), S <= sp,
            lo <= t) + ((t <= hi,) if bounded else ())
    goal = (z3.Not(room_ok(sar, P, f_type, l_type, G, VF, VL)),)
    coeffs, (T, D, RD) = z3.Reals("G0 G1 G2 H0 H1 H2"), z3.Reals("T D RD")
    abstract = (tuple(zip((*gq, *hq), coeffs, strict=True)) + ((tau, T), (room_d, RD))
                + (((d, D),) if bounded else ()))
    claim = Claim("room.piece", defs, hyps, goal, (*insts, ident), ("t",), abstract,
                  (T == tau,) + ((D == d,) if bounded else ()))
    r, _, note = discharge(claim, RLIMIT, 0, {})
    status = "proved" if r == "unsat" else "counterexample" if r == "sat" else "unknown"
    return {"id": "room.piece", "detail": f"{f_type} behind {l_type}, one window, "
            f"{'[c0, c1]' if bounded else '[c0, inf)'}", "status": status,
            "seconds": round(time.perf_counter() - t0, 3), **({"note": note} if note else {})}


def select_lemma(n: int) -> list[dict]:
    """Where t lies in piece k, ``position_at`` and ``speed_at`` read piece k."""
    out = []
    sar = SymArith([])
    traj, ordered = trajectory("v", n)
    t = z3.Real("t")
    for k, p in enumerate(traj.pieces(sar)):
        for name, read, own in (("pair.select", position_at, p.position), ("room.select", speed_at, p.speed)):
            t0 = time.perf_counter()
            q = _solver()
            q.add(*ordered, in_piece(p, t), read(sar, traj, t) != own(sar, t))
            out.append(_entry(name, f"{n} segments, piece {k}", q, t0))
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
    out += [room_piece_lemma(f, lt, b, P) for f in P.types for lt in P.types for b in (True, False)]
    for n in SEGMENTS:
        out += select_lemma(n)
    out += [cover_lemma(nl, nf, b) for nl in SEGMENTS for nf in SEGMENTS for b in (True, False)]
    return out
