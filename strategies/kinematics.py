"""Exact kinematics of piecewise-constant-acceleration trajectories (trusted core).

A ``Trajectory`` starts at t = 0 in state (x0, v0) and follows accelerations
``segments = ((t_0 = 0, a_0), (t_1, a_1), …)``; the last acceleration holds forever.
Under a constant acceleration the position is quadratic in t, so a bumper-to-bumper
gap between two trajectories is piecewise quadratic and its minimum over an interval
is attained at an endpoint or at the vertex — decided in closed form, never sampled.

Two views of one trajectory:

* ``pieces`` — the commanded motion, unclamped, branch-free over any ``Arith``
  (used by the controller's own plan check and by the z3 encoding);
* ``clamped`` — the physical motion: speed held at 0 once it reaches 0 under braking
  and at the limit once it reaches it under acceleration (what SUMO executes).
  For a plan whose speeds stay in [0, v_max] (obligation ``speed``) the two coincide.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from fractions import Fraction

from .arith import Arith, Bool, Num, memoised

#: The most constant-acceleration segments of any trajectory the controllers make or
#: predict (``fallback``: speed up, cruise, brake, rest); the pair lemma is proved for
#: every count up to it (``verify.core.pair``), and the plan check refuses longer ones.
MAX_SEGMENTS = 4
HALF = Fraction(1, 2)


@dataclass(frozen=True)
class Piece:
    """Motion on [t0, t1) (t1 = None: unbounded) from state (x, v) at t0 with accel a."""

    t0: Num
    t1: Num | None
    x: Num
    v: Num
    a: Num

    def position(self, ar: Arith, t: Num) -> Num:
        tau = t - self.t0
        return self.x + self.v * tau + self.a * tau * tau * ar.num(HALF)

    def speed(self, ar: Arith, t: Num) -> Num:
        return self.v + self.a * (t - self.t0)


@dataclass(frozen=True)
class Trajectory:
    x0: Num
    v0: Num
    segments: tuple[tuple[Num, Num], ...]  # (start time, acceleration); first start is 0

    @staticmethod
    def constant(ar: Arith, x0: Num, v0: Num) -> Trajectory:
        return Trajectory(x0, v0, ((ar.num(0), ar.num(0)),))

    def pieces(self, ar: Arith) -> list[Piece]:
        """The unclamped pieces, states carried across breakpoints (no branching).

        A concrete arithmetic's are kept on the trajectory for the one that last asked (a
        pure function of both): over floats the plan check asks for the same state and
        committed trajectories thousands of times per decision round.  Not a field, so
        equality, hashing and ``dataclasses.fields`` never see it.  z3's stay in its own
        memo: where they are kept would change the order z3 meets its terms in, and so
        its models."""
        if not ar.concrete:
            return ar.cached(("pieces", self), lambda: self.build_pieces(ar))
        memo = self.__dict__.get("_pieces")
        if memo is not None and memo[0] is ar:
            return memo[1]
        out = self.build_pieces(ar)
        object.__setattr__(self, "_pieces", (ar, out))
        return out

    def build_pieces(self, ar: Arith) -> list[Piece]:
        out: list[Piece] = []
        x, v = self.x0, self.v0
        half = ar.num(HALF)
        for i, (t0, a) in enumerate(self.segments):
            t1 = self.segments[i + 1][0] if i + 1 < len(self.segments) else None
            out.append(Piece(t0, t1, x, v, a))
            if t1 is not None:
                dt = t1 - t0
                x = x + v * dt + a * dt * dt * half
                v = v + a * dt
        return out

    def at(self, ar: Arith, t: Num) -> tuple[Num, Num]:
        """(position, speed) at t, unclamped, as nested ``ite`` over the pieces: branch-free,
        so over z3 terms it adds no path to explore."""
        ps = self.pieces(ar)
        x, v = ps[-1].position(ar, t), ps[-1].speed(ar, t)
        for p in reversed(ps[:-1]):
            before = ar.lt(t, p.t1)
            x, v = ar.ite(before, p.position(ar, t), x), ar.ite(before, p.speed(ar, t), v)
        return x, v

    def breakpoints(self) -> list[Num]:
        return [t for t, _ in self.segments[1:]]

    def _piece_at(self, ar: Arith, t: Num) -> Piece:
        ps = self.pieces(ar)
        for p in ps[:-1]:
            if ar.decide(ar.lt(t, p.t1), "kin.piece"):
                return p
        return ps[-1]

    def position(self, ar: Arith, t: Num) -> Num:
        return self._piece_at(ar, t).position(ar, t)

    def speed(self, ar: Arith, t: Num) -> Num:
        return self._piece_at(ar, t).speed(ar, t)

    def final_speed(self, ar: Arith) -> Num:
        return self.pieces(ar)[-1].v

    def clamped(self, ar: Arith, v_max: Num) -> Trajectory:
        """The physical motion: the speed saturates at 0 and at ``v_max``.

        Branches on the data (where a bound is reached), so it is meant for
        concrete arithmetics; the result has only non-saturating pieces.
        """
        zero = ar.num(0)
        segs: list[tuple[Num, Num]] = []
        v = self.v0
        ps = self.pieces(ar)
        # Re-integrate with saturation: walk commanded segments, splitting at hits.
        for i, (t0, a) in enumerate(self.segments):
            t1 = ps[i].t1
            at_zero = ar.decide(ar.le(v, zero), "kin.at0") and ar.decide(ar.le(a, zero), "kin.brake")
            at_max = ar.decide(ar.le(v_max, v), "kin.atmax") and ar.decide(ar.le(zero, a), "kin.push")
            if at_zero or at_max:
                segs.append((t0, zero))
                continue
            segs.append((t0, a))
            hit = None
            if ar.decide(ar.lt(a, zero), "kin.decel"):
                hit, v_hit = t0 + ar.div(v, -a, "kin"), zero
            elif ar.decide(ar.lt(zero, a), "kin.accel"):
                hit, v_hit = t0 + ar.div(v_max - v, a, "kin"), v_max
            if hit is not None and (t1 is None or ar.decide(ar.lt(hit, t1), "kin.hit")):
                segs.append((hit, zero))
                v = v_hit
            elif t1 is not None:
                v = v + a * (t1 - t0)
        return Trajectory(self.x0, self.v0, tuple(segs))


@memoised
def gap_ge(ar: Arith, lead: Piece, follow: Piece, length: Num, lo: Num, hi: Num | None, s: Num) -> Bool:
    """Branch-free: x_l(t) − L_l − x_f(t) ≥ s for every t in [lo, hi] (hi None: ∞).

    Both pieces must be valid on the interval.  With τ = t − lo the gap is
    g0 + g1 τ + g2 τ²; its minimum is at an endpoint or, for g2 > 0, at the vertex
    τ* = −g1 / (2 g2) with value g0 − g1² / (4 g2) — compared division-free.
    """
    zero = ar.num(0)
    g0 = lead.position(ar, lo) - length - follow.position(ar, lo)
    g1 = lead.speed(ar, lo) - follow.speed(ar, lo)
    g2 = (lead.a - follow.a) * ar.num(HALF)
    vertex_low = ar.and_(ar.lt(zero, g2), ar.lt(g1, zero), ar.lt(4 * g2 * (g0 - s), g1 * g1))
    if hi is None:
        tail = ar.or_(ar.lt(zero, g2), ar.and_(ar.le(g2, zero), ar.le(zero, g2), ar.le(zero, g1)))
        return ar.and_(ar.le(s, g0), tail, ar.not_(vertex_low))
    d = hi - lo
    g_end = g0 + g1 * d + g2 * d * d
    inside = ar.lt(-g1, 2 * g2 * d)
    return ar.and_(ar.le(s, g0), ar.le(s, g_end), ar.not_(ar.and_(vertex_low, inside)))


def common(ar: Arith, a0: Num, a1: Num | None, b0: Num, b1: Num | None) -> tuple[Num, Num | None]:
    lo = ar.max(a0, b0)
    if a1 is None:
        return lo, b1
    if b1 is None:
        return lo, a1
    return lo, ar.min(a1, b1)


@memoised
def windows(ar: Arith, lead: Trajectory, follow: Trajectory, lo: Num, hi: Num | None
            ) -> list[tuple[Piece, Piece, Num, Num | None, Bool]]:
    """Per piece pair: (lead piece, follow piece, c0, c1, empty) where [c0, c1] is where
    both pieces and [lo, hi] meet (c1 None: unbounded) and ``empty`` says it is empty."""
    out = []
    for pl in lead.pieces(ar):
        for pf in follow.pieces(ar):
            l0, l1 = common(ar, pl.t0, pl.t1, pf.t0, pf.t1)
            c0, c1 = common(ar, l0, l1, lo, hi)
            empty = ar.lt(c1, c0) if c1 is not None else ar.not_(ar.le(c0, c0))
            out.append((pl, pf, c0, c1, empty))
    return out


@memoised
def gaps_hold(
    ar: Arith, lead: Trajectory, follow: Trajectory, length: Num, lo: Num, hi: Num | None, s: Num
) -> Bool:
    """Branch-free: the gap from ``follow`` to ``lead`` stays ≥ s on [lo, hi] (unclamped);
    sound by the pair lemma (``verify.core.pair``)."""
    return ar.all_of(unless(ar, empty, lambda pl=pl, pf=pf, c0=c0, c1=c1:
                            gap_ge(ar, pl, pf, length, c0, c1, s))
                     for pl, pf, c0, c1, empty in windows(ar, lead, follow, lo, hi))


def unless(ar: Arith, empty: Bool, check: Callable[[], Bool]) -> Bool:
    """empty ∨ check(), lazily: a concrete arithmetic does not build ``check`` for an
    empty window (over z3 terms the same disjunction)."""
    return ar.any_of(c() for c in (lambda: empty, check))


def min_gap(
    ar: Arith, lead: Trajectory, follow: Trajectory, length: Num, t0: Num, t1: Num
) -> tuple[Num, Num]:
    """Closed-form minimum of x_l(t) − L_l − x_f(t) over [t0, t1] and the instant it occurs.

    Takes the trajectories as given (pass ``clamped`` ones for physical motion).
    Concrete arithmetics only: it branches on the data.
    """
    lp, fp = lead.pieces(ar), follow.pieces(ar)
    times = [t0, t1]
    for p in lp + fp:
        if p.t1 is not None and ar.lt(t0, p.t1) and ar.lt(p.t1, t1):
            times.append(p.t1)
    times.sort(key=float)
    best: tuple[Num, Num] | None = None
    for a, b in zip(times, times[1:], strict=False):
        pl, pf = _piece_on(ar, lp, a), _piece_on(ar, fp, a)
        cands = [a, b]
        da = pl.a - pf.a
        if ar.lt(ar.num(0), da):  # convex gap: the vertex may lie inside
            tv = a + ar.div(pf.speed(ar, a) - pl.speed(ar, a), da, "kin.vertex")
            if ar.lt(a, tv) and ar.lt(tv, b):
                cands.append(tv)
        for t in cands:
            g = pl.position(ar, t) - length - pf.position(ar, t)
            if best is None or ar.lt(g, best[0]):
                best = (g, t)
    if best is None:  # t0 == t1
        pl, pf = _piece_on(ar, lp, t0), _piece_on(ar, fp, t0)
        best = (pl.position(ar, t0) - length - pf.position(ar, t0), t0)
    return best


def _piece_on(ar: Arith, ps: list[Piece], t: Num) -> Piece:
    """The piece valid on [t, next breakpoint)."""
    for p in ps[:-1]:
        if ar.lt(t, p.t1):
            return p
    return ps[-1]
