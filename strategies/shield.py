"""The runtime shield of the ``braking`` traffic model (SPEC §7), ModelPlex-style.

One planned follower f and a vehicle l ahead of it in its lane (planned or not: l is
treated as arbitrary within its bounds, which makes the pair argument compositional;
``command_lane`` applies it to every vehicle ahead).  Symbols: gap g = x_l − L_l − x_f, speeds v_f, v_l in
[0, v_max], braking capabilities b_f, b_l and f's acceleration A_f (Table 1), the
control step ρ = P.step, S = P.S_safe, and

    b' = min(b_f, b_l),   c_f = 1 / (2 b'),   c_l = 1 / (2 b_l),   u⁺ = max(u, 0).

Derivation (what ``verify/core/shield.py`` proves in z3, continuous time):

* Stopping points σ_f = x_f + v_f² c_f (f braking at b') and σ_l = x_l + v_l² c_l
  (l braking at b_l).  The invariant (safe set) is

      Inv(g, v_f, v_l) :=  g ≥ S  ∧  g − S ≥ v_f² c_f − v_l² c_l
                       ⇔  g ≥ S + [v_f²/(2b') − v_l²/(2b_l)]₊ ⇔ g ≥ S ∧ σ_f ≤ σ_l − L_l − S.

* (F1) Along any admissible leader motion σ_l never decreases: dσ_l/dt = v_l (1 + a_l/b_l)
  ≥ 0 for a_l ≥ −b_l, and 0 at rest.
* (F2) Along f's motion at a constant a, dσ_f/dt = v_f (1 + a/b'): ≤ 0 for a ≤ −b', ≥ 0
  otherwise, and ≥ 0 while clamped (speed held at 0 or v_max).  So over a step σ_f is
  largest at its start (a ≤ −b') or at its end (a > −b').
* (F3) If σ_f(t) ≤ σ_l(t) − L_l − S on an interval and g ≥ S at its start, then g ≥ S on
  all of it: wherever g < S that inequality gives v_f² c_f < v_l² c_l, and c_f ≥ c_l
  (b' ≤ b_l), so v_f < v_l and g is increasing — g cannot cross S downwards.  This is
  the RSS pitfall: with b_f > b_l in place of b', c_f < c_l and the gap can dip below S
  in the interior of a braking manoeuvre although the stopping points are in order.
  b' ≤ b_f is what lets f's response −b_f satisfy a ≤ −b' in (F2); min(b_f, b_l) is
  the least conservative choice meeting both.

Monitor for the next step, commanded acceleration a (observed at the step's start,
held for ρ; f reacts from the next step).  (F2) needs an upper bound of σ_f(ρ) for the
physical (clamped) motion: a_e = max(a, −v_f/ρ) (below it f stops inside the step and
then holds 0; the formula at a_e bounds that from above),

    d̄ = v_f ρ + a_e ρ²/2   (≥ f's displacement),   v̄ = min(v_max, v_f + a_e ρ)   (≥ its speed),
    Safe_ρ(g, v_f, v_l, a) := −b_f ≤ a ≤ A_f ∧ Inv(g, v_f, v_l)
                              ∧ (a ≤ −b'  ∨  g − S ≥ d̄ + v̄² c_f − v_l² c_l).

Response: if Safe_ρ holds, f takes a; otherwise it brakes at b_f (to rest, then holds 0)
— a ≤ −b', so Inv alone carries it.  Either way Inv holds at every instant of the step
and again at its end (obligation ``shield``, parts a and b), whatever l does.

Leader over-approximation.  An admissible leader satisfies v_l(t) ≥ max(0, v_l − b_l t)
(comparison lemma: v' ≥ −b_l while v > 0, and v ≥ 0) and, integrating,
x_l(t) ≥ x_l + d_l(t) with d_l(t) = v_l τ − b_l τ²/2, τ = min(t, v_l/b_l).  The proof
quantifies over the whole box {X ≥ x_l + d_l(t), max(0, v_l − b_l t) ≤ V ≤ v_max}, a
superset of the reachable set, so no behaviour is left out; Inv is monotone increasing
in x_l and in v_l ≥ 0, so the box's corner — l braking at b_l — is the worst case,
which is the behaviour the exact re-check of a counterexample replays.

Hand-back and entry.  Inv mentions neither the leader's plan nor f's: a vehicle released
by a plan changes no pair in which it is the leader (the argument already treats every
leader as arbitrary).  A pair whose follower enters or stays under the shield (released
to its own driving with its commands through ``command``, joining a new plan, a new
leader by a lane change or a cut-in) carries the invariant on iff it holds Inv at a step
boundary, when f chooses its next command; mid-step, with f committed to a until the
next boundary, the condition is Safe_ρ(a) (part a proves Inv at every t of the step, so a
residual step is covered).  When b_f ≤ b_l the release condition cannot be weakened: outside
Inv, l braking at b_l against f braking at b_f ends below S.  A leader that changes lanes
away uncovers a new pair, whose Inv follows from nothing: ``command_lane`` therefore
monitors f against every vehicle ahead in its lane (each pair is the same lemma).

Plan-time room (so that the shield stays silent when traffic behaves as predicted):

    D_ρ(v_f, v_l; a) := v_f ρ + a⁺ ρ²/2 + (v_f + a⁺ ρ)² c_f − v_l² c_l,
    Room_ρ(g, v_f, v_l; a) := g ≥ S + [D_ρ(v_f, v_l; a)]₊.

Room_ρ(a) ⇒ Safe_ρ(a') for every a' ∈ [−b_f, a], a ≤ A_f (a⁺ ≥ a_e, and the bound grows
with a), so a plan that keeps Room_ρ(A_f) passes the monitor with any command up to A_f.
On one pair of pieces v_f(t), v_l(t) are linear in t, so g(t) − S and g(t) − S − D_ρ are
quadratics in t: ``room_ge`` decides Room_ρ on an interval by endpoints and vertex,
branch-free, with the test of ``kinematics.gap_ge``.

``Rule`` carries deliberate weakenings (no reaction term; b_f in place of b') so the tests
show that the z3 proof refutes them; ``SOUND`` is the shield.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from dataclasses import dataclass
from fractions import Fraction

from .arith import Arith, Bool, ExactArith, Num, memoised
from .kinematics import Piece, Trajectory, unless, windows
from .params import Params

HALF = Fraction(1, 2)


@dataclass(frozen=True)
class Rule:
    """The shield's formulas, or a weakened variant of them (for the refutation tests).

    ``reaction``: the step term of Safe_ρ and D_ρ (False: Safe_ρ = Inv, D_ρ without ρ).
    ``capability``: ``"min"`` uses b' = min(b_f, b_l); ``"own"`` uses b_f (RSS's choice).
    """

    reaction: bool = True
    capability: str = "min"

    def __post_init__(self) -> None:
        if self.capability not in ("min", "own"):
            raise ValueError(f"capability must be 'min' or 'own', not {self.capability!r}")


SOUND = Rule()
NO_REACTION = Rule(reaction=False)
OWN_DECEL = Rule(capability="own")


def b_prime(P: Params, f_type: str, l_type: str, rule: Rule = SOUND) -> Fraction:
    """b' = min(b_f, b_l) (``rule.capability == "own"``: b_f)."""
    b_f, b_l = P.types[f_type].decel, P.types[l_type].decel
    return b_f if rule.capability == "own" else min(b_f, b_l)


def excess(ar: Arith, P: Params, f_type: str, l_type: str, v_f: Num, v_l: Num,
           rule: Rule = SOUND) -> Num:
    """v_f²/(2b') − v_l²/(2b_l): how much farther f needs to stop than l (may be < 0)."""
    c_f, c_l = stop_coeffs(P, f_type, l_type, rule)
    return v_f * v_f * ar.num(c_f) - v_l * v_l * ar.num(c_l)


@functools.lru_cache(maxsize=256)
def stop_coeffs(P: Params, f_type: str, l_type: str, rule: Rule = SOUND) -> tuple[Fraction, Fraction]:
    """(1/(2b'), 1/(2b_l)) of ``excess``, exactly; once per parameter set."""
    return 1 / (2 * b_prime(P, f_type, l_type, rule)), 1 / (2 * P.types[l_type].decel)


def inv(ar: Arith, P: Params, f_type: str, l_type: str, g: Num, v_f: Num, v_l: Num,
        rule: Rule = SOUND) -> Bool:
    """Inv(g, v_f, v_l): g ≥ S + [v_f²/(2b') − v_l²/(2b_l)]₊ (the safe set)."""
    room = g - ar.num(P.S_safe)
    return ar.and_(ar.le(ar.num(0), room), ar.le(excess(ar, P, f_type, l_type, v_f, v_l, rule), room))


def reach_bound(ar: Arith, P: Params, v_f: Num, a: Num) -> tuple[Num, Num]:
    """(d̄, v̄): upper bounds of f's displacement and speed after one step at a from v_f,
    speed clamped in [0, v_max].  a_e = max(a, −v_f/ρ) keeps v_f + a_e ρ ≥ 0: a vehicle
    that stops inside the step travels at most v_f ρ/2, which a_e = −v_f/ρ gives."""
    rho = ar.num(P.step)
    a_e = ar.max(a, -v_f * ar.num(1 / P.step))
    d = v_f * rho + a_e * rho * rho * ar.num(HALF)
    v = ar.min(ar.num(P.v_max), v_f + a_e * rho)
    return d, v


def safe_step(ar: Arith, P: Params, f_type: str, l_type: str, g: Num, v_f: Num, v_l: Num, a: Num,
              rule: Rule = SOUND) -> Bool:
    """Safe_ρ(g, v_f, v_l, a): f may hold a for the next step (module docstring)."""
    ft = P.types[f_type]
    act = ar.and_(ar.le(ar.num(-ft.decel), a), ar.le(a, ar.num(ft.accel)))
    base = inv(ar, P, f_type, l_type, g, v_f, v_l, rule)
    if not rule.reaction:
        return ar.and_(act, base)
    hard = ar.le(a, ar.num(-b_prime(P, f_type, l_type, rule)))  # (F2): σ_f only falls
    d, v = reach_bound(ar, P, v_f, a)
    later = ar.le(d + excess(ar, P, f_type, l_type, v, v_l, rule), g - ar.num(P.S_safe))
    return ar.and_(act, base, ar.or_(hard, later))


def command_lane(ar: Arith, P: Params, f_type: str, v_f: Num, ahead: Sequence[tuple[str, Num, Num]],
                 a_planned: Num, rule: Rule = SOUND) -> tuple[Num, str | None]:
    """The shield's decision for f's next step against every vehicle ahead of it in its
    lane: ``ahead`` holds (l_type, g, v_l) per vehicle, g to its rear bumper.

    ``a_planned`` if Safe_ρ holds against each; otherwise −b_f with reason ``"monitor"``
    (Safe_ρ fails, every pair in Inv: the response the proof assumes) or
    ``"outside_invariant"`` (some pair is not in Inv: an entry broke its condition; braking
    is still the best response, but nothing is proved from there).  Every vehicle ahead,
    not only the immediate leader: when the leader changes lanes away, the vehicle it
    uncovers becomes f's leader, and Inv of that pair is implied by nothing else (the
    leader may have been closing in on it).  Pair by pair the paths are those of the
    one-leader proof, with more conjuncts in the path condition.  Nobody ahead: ``a_planned``.
    """
    ok = [safe_step(ar, P, f_type, lt, g, v_f, vl, a_planned, rule) for lt, g, vl in ahead]
    if ar.decide(ar.and_(*ok), "shield.monitor"):
        return a_planned, None
    brake = ar.num(-P.types[f_type].decel)
    if ar.decide(ar.and_(*[inv(ar, P, f_type, lt, g, v_f, vl, rule) for lt, g, vl in ahead]), "shield.inv"):
        return brake, "monitor"
    return brake, "outside_invariant"


def command(ar: Arith, P: Params, f_type: str, l_type: str, g: Num, v_f: Num, v_l: Num,
            a_planned: Num, rule: Rule = SOUND) -> tuple[Num, str | None]:
    """``command_lane`` for one vehicle ahead: (acceleration for the next step, reason or None).

    The proof takes the physical motion over the step (at the command, speed clamped; a
    stop inside the step at −b_f).  A replay that executes such a stop by setSpeed(0) under
    SUMO's ballistic update moves v ρ/2 in that step, up to b'ρ²/8 (≤ 5.7 mm) farther."""
    return command_lane(ar, P, f_type, v_f, ((l_type, g, v_l),), a_planned, rule)


def room_distance(ar: Arith, P: Params, f_type: str, l_type: str, v_f: Num, v_l: Num,
                  a: Num | None = None, rule: Rule = SOUND) -> Num:
    """D_ρ(v_f, v_l; a) = v_f ρ + a⁺ρ²/2 + (v_f + a⁺ρ)²/(2b') − v_l²/(2b_l) (not clipped at
    0); ``a`` None: A_f.  Room_ρ is g ≥ S + [D_ρ]₊."""
    if not rule.reaction:
        return excess(ar, P, f_type, l_type, v_f, v_l, rule)
    rho = ar.num(P.step)
    ap = ar.max(ar.num(P.types[f_type].accel) if a is None else a, ar.num(0))
    return (v_f * rho + ap * rho * rho * ar.num(HALF)
            + excess(ar, P, f_type, l_type, v_f + ap * rho, v_l, rule))


def room_ok(ar: Arith, P: Params, f_type: str, l_type: str, g: Num, v_f: Num, v_l: Num,
            a: Num | None = None, rule: Rule = SOUND) -> Bool:
    """Room_ρ(g, v_f, v_l; a): g ≥ S + [D_ρ(v_f, v_l; a)]₊ at one instant."""
    room = g - ar.num(P.S_safe)
    return ar.and_(ar.le(ar.num(0), room),
                   ar.le(room_distance(ar, P, f_type, l_type, v_f, v_l, a, rule), room))


def quad_ge0(ar: Arith, c0: Num, c1: Num, c2: Num, d: Num | None) -> Bool:
    """Branch-free: c0 + c1 τ + c2 τ² ≥ 0 for every τ in [0, d] (d None: [0, ∞)).

    The minimum is at an endpoint or, for c2 > 0, at the vertex τ* = −c1/(2 c2) with
    value c0 − c1²/(4 c2) — the test of ``kinematics.gap_ge``, division-free."""
    zero = ar.num(0)
    vertex_low = ar.and_(ar.lt(zero, c2), ar.lt(c1, zero), ar.lt(4 * c2 * c0, c1 * c1))
    if d is None:
        tail = ar.or_(ar.lt(zero, c2), ar.and_(ar.le(c2, zero), ar.le(zero, c2), ar.le(zero, c1)))
        return ar.and_(ar.le(zero, c0), tail, ar.not_(vertex_low))
    c_end = c0 + c1 * d + c2 * d * d
    inside = ar.lt(-c1, 2 * c2 * d)
    return ar.and_(ar.le(zero, c0), ar.le(zero, c_end), ar.not_(ar.and_(vertex_low, inside)))


def room_coeffs(ar: Arith, P: Params, lead: Piece, follow: Piece, L_l: Num, lo: Num, f_type: str,
                l_type: str, a: Num | None = None, s: Num | None = None, rule: Rule = SOUND
                ) -> tuple[tuple[Num, Num, Num], tuple[Num, Num, Num]]:
    """The two quadratics of Room_ρ in τ = t − lo on one piece pair: g(t) − s and
    g(t) − s − D_ρ(v_f(t), v_l(t); a), each as (c0, c1, c2)."""
    s = ar.num(P.S_safe) if s is None else s
    rho = ar.num(P.step)
    c_f, c_l = (ar.num(c) for c in stop_coeffs(P, f_type, l_type, rule))
    # The gap's coefficients, as in kinematics.gap_ge.
    g0 = lead.position(ar, lo) - L_l - follow.position(ar, lo) - s
    g1 = lead.speed(ar, lo) - follow.speed(ar, lo)
    g2 = (lead.a - follow.a) * ar.num(HALF)
    vf0, vl0, af, al = follow.speed(ar, lo), lead.speed(ar, lo), follow.a, lead.a
    if rule.reaction:
        ap = ar.max(ar.num(P.types[f_type].accel) if a is None else a, ar.num(0))
        w0 = vf0 + ap * rho  # v_f + a⁺ρ at lo; its slope is af
        k0 = vf0 * rho + ap * rho * rho * ar.num(HALF)
        k1 = af * rho
    else:
        w0, k0, k1 = vf0, ar.num(0), ar.num(0)
    h0 = g0 - (k0 + w0 * w0 * c_f - vl0 * vl0 * c_l)
    h1 = g1 - (k1 + 2 * w0 * af * c_f - 2 * vl0 * al * c_l)
    h2 = g2 - (af * af * c_f - al * al * c_l)
    return (g0, g1, g2), (h0, h1, h2)


@memoised
def room_ge(ar: Arith, P: Params, lead: Piece, follow: Piece, L_l: Num, lo: Num, hi: Num | None,
            f_type: str, l_type: str, a: Num | None = None, s: Num | None = None,
            rule: Rule = SOUND) -> Bool:
    """Branch-free: Room_ρ at every t in [lo, hi] (hi None: ∞) for the predicted motion.

    g(t) − s ≥ 0 and g(t) − s − D_ρ(v_f(t), v_l(t); a) ≥ 0, both quadratics in τ = t − lo
    (v_f, v_l linear in t on one piece pair, ``room_coeffs``), by ``quad_ge0``.  ``a``
    None: A_f (then Safe_ρ holds for every command up to A_f, so any plan piece with
    acceleration ≤ A_f passes the monitor); or the follower piece's own acceleration.
    ``s`` None: S_safe (a caller may add a float margin).  Both pieces must be valid on
    the interval and the speeds in [0, v_max] there (the plan's ``speed`` check): the
    lemma assumes it.
    """
    gq, hq = room_coeffs(ar, P, lead, follow, L_l, lo, f_type, l_type, a, s, rule)
    d = None if hi is None else hi - lo
    return ar.and_(quad_ge0(ar, *gq, d), quad_ge0(ar, *hq, d))


@memoised
def rooms_hold(ar: Arith, P: Params, lead: Trajectory, follow: Trajectory, L_l: Num, lo: Num,
               hi: Num | None, f_type: str, l_type: str, a: Num | None = None, s: Num | None = None,
               rule: Rule = SOUND) -> Bool:
    """Branch-free: ``room_ge`` on every piece pair's window of [lo, hi] — the windows of
    ``kinematics.windows``, so the pair lemma's ``pair.cover`` covers this check too: the
    plan-time check for a follower (``strategies.safety``)."""
    return ar.all_of(unless(ar, empty, lambda pl=pl, pf=pf, c0=c0, c1=c1:
                            room_ge(ar, P, pl, pf, L_l, c0, c1, f_type, l_type, a, s, rule))
                     for pl, pf, c0, c1, empty in windows(ar, lead, follow, lo, hi))


def room_spacing(ar: Arith, P: Params, f_type: str, l_type: str, v: Num) -> Num:
    """S_safe + D̂(v): the spacing ``reference`` plans a gap to, for a follower ending at
    speed v ∈ [0, v_max] behind a leader ending no slower — Room_ρ(A_f) then holds in the
    tail.  D_ρ(v_f, v_l) falls as v_l grows, so the equal-speed D(v) = D_ρ(v, v) bounds
    every such tail; it grows with v_f, so a speed bound of the follower may stand in for
    v.  D(v) is a quadratic in v with leading coefficient c_f − c_l ≥ 0 (b' ≤ b_l), so its
    chord D̂ over [0, v_max] bounds it from above and is > 0; it is D itself wherever
    c_f = c_l (every type pair but a CAT behind a CAV).  Linear in v, so the case formulas
    stay of the paper's degree."""
    c0, c1 = spacing_line(P, f_type, l_type)
    return ar.num(c0) + ar.num(c1) * v


@functools.lru_cache(maxsize=256)
def spacing_line(P: Params, f_type: str, l_type: str) -> tuple[Fraction, Fraction]:
    """(S_safe + D(0), (D(v_max) − D(0)) / v_max): ``room_spacing``'s line, exactly (a
    function of the parameters alone, so computed once per parameter set)."""
    ex = ExactArith()
    d0, d1 = (room_distance(ex, P, f_type, l_type, ex.num(u), ex.num(u)).lo for u in (0, P.v_max))
    return P.S_safe + d0, (d1 - d0) / P.v_max


def step_state(ar: Arith, P: Params, x: Num, v: Num, a: Num, t: Num) -> tuple[Num, Num]:
    """(x, v) after t ≥ 0 at the commanded a, the speed clamped in [0, v_max] (held at 0
    under braking, at v_max under acceleration).  Branches on the data: concrete
    arithmetics only (the physical motion the exact re-check and the tests replay)."""
    zero, v_max = ar.num(0), ar.num(P.v_max)
    if ar.decide(ar.lt(a, zero), "shield.brake"):
        t_hit, v_hit = ar.div(v, -a, "shield"), zero
    elif ar.decide(ar.lt(zero, a), "shield.push"):
        t_hit, v_hit = ar.div(v_max - v, a, "shield"), v_max
    else:
        return x + v * t, v
    if ar.decide(ar.le(t_hit, t), "shield.hit"):
        return x + (v + v_hit) * t_hit * ar.num(HALF) + v_hit * (t - t_hit), v_hit
    return x + v * t + a * t * t * ar.num(HALF), v + a * t


def release_ok(ar: Arith, P: Params, f_type: str, v_f: Num, ahead: Sequence[tuple[str, Num, Num]],
               rule: Rule = SOUND) -> Bool:
    """The hand-back condition (module docstring, "Hand-back and entry"): Inv against every
    vehicle ahead of f in its lane, ``ahead`` as in ``command_lane`` (nobody ahead: true).

    A vehicle leaving the shield (released by a plan, at a plan's end) is let go only at a
    step boundary where this holds; part ``handback`` of the proof shows that from there the
    monitor accepts −b_f, so a follower that keeps braking available stays in Inv whatever
    its leaders do.  What the driver it is handed to then does is outside the proof."""
    return ar.and_(*[inv(ar, P, f_type, lt, g, v_f, vl, rule) for lt, g, vl in ahead])


def reach_gap(ar: Arith, P: Params, f_type: str, v_f: Num) -> Num:
    """A gap from f beyond which a leader of any type at any speed in [0, v_max] cannot
    make the shield intervene: g ≥ reach_gap ⇒ Inv and Safe_ρ(a) for every a in
    [−b_f, A_f], with b_min the least decel of any type (b' ≥ b_min):

        reach_gap = S + v_f ρ + A_f ρ²/2 + (v_f + A_f ρ)² / (2 b_min).

    Why: a_e ≤ max(a, 0) ≤ A_f, so d̄ ≤ v_f ρ + A_f ρ²/2 and 0 ≤ v̄ ≤ v_f + A_f ρ; excess
    ≤ v̄² c_f ≤ (v_f + A_f ρ)²/(2 b_min) (the leader's term is ≥ 0); Inv needs only
    v_f² c_f, which is smaller.  A caller that monitors f against every vehicle ahead may
    skip those this far away: ``command_lane`` answers the same without them."""
    rho, a_f = ar.num(P.step), ar.num(P.types[f_type].accel)
    b_min = min([P.types[f_type].decel, *(t.decel for t in P.types.values())])
    w = v_f + a_f * rho
    return ar.num(P.S_safe) + v_f * rho + a_f * rho * rho * ar.num(HALF) + w * w * ar.num(1 / (2 * b_min))
