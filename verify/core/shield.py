"""The z3 proof of the ``shield`` obligation in the ``braking`` model (SPEC §3, §7; trusted core).

The formulas are those of ``strategies/shield.py`` over z3 terms (``SymArith``); the runtime
decision ``command`` (``command_lane`` with one vehicle ahead; with more, a pair's path
condition only gains conjuncts) is explored path by path: the proof is about the code the
replay runs.  Every type pair, speeds in [0, v_max] (rest included), t ∈ [0, ρ] (continuous):

* ``step.monitor.gap`` / ``.inv`` — the path of ``command`` that keeps a_p (any real):
  Inv ∧ Safe_ρ(a_p) ⇒ for every leader state (X, V) in its reachable box at t,
  X − x_f(t) ≥ S and Inv(X − x_f(t), v_f(t), V);
* ``step.brake.gap`` / ``.inv`` — every other path answers −b_f: Inv ⇒ the same;
* ``handback`` — the release condition Inv: from Inv the monitor accepts −b_f, and when
  b_f ≤ b_l no weaker condition works (outside Inv both braking at full end below S);
* ``room`` — ``room_ge`` (spacing s ≥ S) on [lo, hi] or [lo, ∞), bound a_b ∈ [−b_f, A_f] ⇒
  Safe_ρ(g(t), v_f(t), v_l(t), a) for every t in it, a ∈ [−b_f, a_b], speeds in range.

f's clamped motion is encoded exactly with τ ≤ t, the instant up to which it moves at a:
v = v_f + a τ ∈ [0, v_max], τ < t only where v hits the bound it moves towards.  The leader
is the box {X ≥ g + d_l(t), max(0, v_l − b_l t) ≤ V ≤ v_max} (x_f(0) = 0), a superset of
its reachable set.  Each claim is discharged by small nonlinear lemmas (nlsat, case
splits exhaustive on their face) and a linear composition of their conclusions; only
where that fails is the whole query asked, the only source of models.  ``proved`` only on
unsat (with satisfiable hypotheses); a model is a ``counterexample`` only once ``recheck``
reproduces it over exact rationals on the computed motion of the step (the leader braking
at b_l, the box's worst corner); else ``unknown``.  Budget: z3's rlimit, fixed seed.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from fractions import Fraction
from itertools import product

import z3
from mergeproof.strategies import shield as sh
from mergeproof.strategies.arith import ExactArith, Undecided
from mergeproof.strategies.kinematics import Piece
from mergeproof.strategies.params import DEFAULT, Params
from mergeproof.strategies.shield import SOUND, Rule

from .symbolic import SymArith, explore

PAIRS = (("CAV", "CAV"), ("CAV", "CAT"), ("CAT", "CAV"), ("CAT", "CAT"))
PARTS = ("step.monitor.gap", "step.monitor.inv", "step.brake.gap", "step.brake.inv", "handback", "room")
RLIMIT = 5_000_000  # z3 resource units per query (about 5 s here; the proved ones use far less)


def _q(f: Fraction | int) -> z3.ArithRef:
    return z3.RealVal(f"{Fraction(f).numerator}/{Fraction(f).denominator}")


def both(c: z3.BoolRef) -> tuple[z3.BoolRef, z3.BoolRef]:
    """A case split that is exhaustive by construction."""
    return (c, z3.Not(c))


def solve(fs: list[z3.BoolRef], rlimit: int, seed: int, linear: bool = False
          ) -> tuple[str, z3.ModelRef | None]:
    """sat / unsat / unknown of ∧fs, a fresh solver, a deterministic budget (the timeout only
    guards against a runaway query).  nlsat, or (``linear``) z3's SMT core with products as
    opaque atoms: an unsat is still an unsat, only completeness is lost."""
    s = z3.Solver() if linear else z3.SolverFor("QF_NRA")
    if linear:
        s.set("smt.arith.nl", False)
    s.set(rlimit=rlimit, random_seed=seed, timeout=120_000)
    s.add(*fs)
    r = s.check()
    if r == z3.sat:
        return "sat", s.model()
    return ("unsat" if r == z3.unsat else "unknown"), None


@dataclass(frozen=True)
class Lemma:
    """∧premises ⇒ concl, proved as unsat of premises ∧ ¬concl on every combination of
    ``splits`` (each an exhaustive list: [c, ¬c], or the disjuncts of a premise)."""

    name: str
    premises: tuple[z3.BoolRef, ...]
    concl: z3.BoolRef
    splits: tuple[tuple[z3.BoolRef, ...], ...] = ()
    # An instance of a proved lemma without premises: concl must be that lemma's concl
    # with its variables replaced by terms (checked syntactically; no solver needed).
    instance_of: tuple[Lemma, tuple[tuple[z3.ArithRef, z3.ArithRef], ...]] | None = None

    def prove(self, rlimit: int, seed: int) -> str:
        ors = [{c.get_id() for c in p.children()} for p in self.premises if z3.is_or(p)]
        if not all(len(alts) == 2 and alts[1].eq(z3.Not(alts[0])) or {c.get_id() for c in alts} in ors
                   for alts in self.splits):  # each split must be exhaustive on its face
            return "unknown"
        if self.instance_of is not None:
            gen, pairs = self.instance_of
            same = not self.premises and not gen.premises and z3.substitute(gen.concl, *pairs).eq(self.concl)
            return gen.prove(rlimit, seed) if same else "unknown"
        for combo in product(*self.splits):
            r, _ = solve([*self.premises, *combo, z3.Not(self.concl)], rlimit, seed)
            if r != "unsat":
                return r
        return "unsat"


@dataclass(frozen=True)
class Claim:
    """``defs`` ∧ ``hyps`` ∧ ``goal`` (the negated conclusion) must be unsat.  Discharged as
    the lemmas (premises among ``defs`` + ``hyps``, so their conclusions are consequences)
    plus the composition: ``hyps`` without ``defs`` (a weakening), with the conclusions."""

    kind: str
    defs: tuple[z3.BoolRef, ...]
    hyps: tuple[z3.BoolRef, ...]
    goal: tuple[z3.BoolRef, ...]
    lemmas: tuple[Lemma, ...]
    names: tuple[str, ...]  # the state variables a model is re-checked on
    # (term, fresh variable) replaced everywhere in the composition — a generalisation, so
    # its unsat is final — plus ``links`` that hold for the variables' intended values.
    abstract: tuple[tuple[z3.ArithRef, z3.ArithRef], ...] = ()
    links: tuple[z3.BoolRef, ...] = ()

    def composition(self) -> list[z3.BoolRef]:
        fs = [*self.hyps, *[lm.concl for lm in self.lemmas], *self.goal]
        if self.abstract:
            fs = [z3.substitute(f, *self.abstract) for f in fs]
        return fs + list(self.links)


class StepKit:
    """One pair over one step with f's command ``a`` (a variable or the constant −b_f):
    the state g, v_f, v_l, t ∈ [0, ρ]; f's clamped motion (x, v) at t through τ ≤ t, the
    instant up to which it moves at a; the leader's braking corner (d_l, V_c) and its box."""

    def __init__(self, P: Params, f_type: str, l_type: str, rule: Rule, a: z3.ArithRef) -> None:
        self.P, self.ft, self.lt, self.rule = P, f_type, l_type, rule
        g, vf, vl, t, tau, X, V, x, v, dl, Vc = z3.Reals("g v_f v_l t tau X V x v d_l V_c")
        self.X, self.V, self.x, self.v = X, V, x, v
        ar = self.ar = SymArith([])
        vmax, rho, S = _q(P.v_max), _q(P.step), _q(P.S_safe)
        b_l, ft = _q(P.types[l_type].decel), P.types[f_type]
        bp = _q(sh.b_prime(P, f_type, l_type, rule))
        c_f, c_l = 1 / (2 * bp), 1 / (2 * b_l)
        moves = v == vf + a * tau
        self.motion = (tau == t, z3.And(a < 0, v == 0), z3.And(a > 0, v == vmax))
        self.leader = both(t * b_l <= vl)
        tl = z3.If(self.leader[0], t, vl / b_l)  # l's braking stops at v_l/b_l
        self.defs = (moves, x == vf * tau + a * tau * tau / 2 + v * (t - tau), 0 <= tau, tau <= t,
                     z3.Or(*self.motion), dl == vl * tl - b_l * tl * tl / 2,
                     Vc == z3.If(self.leader[0], vl - b_l * t, 0))
        self.domain = (0 <= vf, vf <= vmax, 0 <= vl, vl <= vmax, 0 <= t, t <= rho, 0 <= v, v <= vmax,
                       _q(-ft.decel) <= a, a <= _q(ft.accel))
        self.box = (X >= g + dl, V >= vl - b_l * t, V >= 0, V <= vmax)
        self.inv0 = sh.inv(ar, P, f_type, l_type, g, vf, vl, rule)
        d, vb = sh.reach_bound(ar, P, vf, a)
        hard = a <= -bp
        pre = self.defs + self.domain
        splits = (self.motion, both(hard), both(-vf / rho <= a), both(vmax <= vf + a * rho))
        self.l1 = Lemma("follower stopping point", pre, z3.And(
            z3.Implies(hard, x + v * v * c_f <= vf * vf * c_f),
            z3.Implies(z3.Not(hard), x + v * v * c_f <= d + vb * vb * c_f)), splits)
        self.l2 = Lemma("leader corner", pre + self.box, z3.And(
            dl + Vc * Vc * c_l == vl * vl * c_l, Vc >= 0, V >= Vc, V * V >= Vc * Vc,
            z3.Implies(Vc <= v, Vc * Vc * c_l <= v * v * c_f)), (self.leader,))
        self.l3 = Lemma("leader pulls away", pre, z3.Implies(z3.And(a >= -b_l, Vc > v), dl >= x),
                        (self.motion, self.leader))
        self.l5 = Lemma("f brakes harder than l", pre + (self.inv0,),
                        z3.Implies(a < -b_l, g + dl - x >= S), (self.motion, self.leader))

    def claims(self, pc: tuple[z3.BoolRef, ...], part: str, names: tuple[str, ...]) -> list[Claim]:
        hyps = self.domain + self.box + (self.inv0,) + pc
        room = self.X - self.x - _q(self.P.S_safe)
        gap = (room < 0,)
        exc = (sh.excess(self.ar, self.P, self.ft, self.lt, self.v, self.V, self.rule) > room,)
        return [Claim(f"{part}.gap", self.defs, hyps, gap, (self.l1, self.l2, self.l3, self.l5), names),
                Claim(f"{part}.inv", self.defs, hyps, exc, (self.l1, self.l2), names)]


def step_claims(P: Params, f_type: str, l_type: str, rule: Rule) -> dict[str, list[Claim]]:
    """Parts step.monitor.* (the path of ``command`` that keeps a_p) and step.brake.*
    (every other path: they answer the constant −b_f, so one query covers them all, with
    their path conditions dropped — dropping hypotheses only weakens a query)."""
    a = z3.Real("a_p")
    g, vf, vl = z3.Reals("g v_f v_l")
    paths = explore(lambda ar: sh.command(ar, P, f_type, l_type, g, vf, vl, a, rule))
    brake = _q(-P.types[f_type].decel)
    assert all(z3.is_true(z3.simplify(p.value[0] == brake)) for p in paths if p.value[1] is not None)
    out: dict[str, list[Claim]] = {}
    for p in paths:
        if p.value[1] is None:
            assert p.value[0].eq(a) and not p.axioms
            for c in StepKit(P, f_type, l_type, rule, a).claims(tuple(p.guards), "step.monitor",
                                                              ("g", "v_f", "v_l", "a_p", "t")):
                out.setdefault(c.kind, []).append(c)
    for c in StepKit(P, f_type, l_type, rule, brake).claims((), "step.brake", ("g", "v_f", "v_l", "t")):
        out[c.kind] = [c]
    return out


def handback_claims(P: Params, f_type: str, l_type: str, rule: Rule) -> list[Claim]:
    """Release condition Inv: from Inv the monitor accepts −b_f (a released follower always
    has an accepted command; ``command`` never answers ``outside_invariant`` from Inv); when
    b_f ≤ b_l, outside Inv (g ≥ S) both braking at full end below S: Inv is the weakest."""
    ar = SymArith([])
    g, vf, vl = z3.Reals("g v_f v_l")
    vmax, S = _q(P.v_max), _q(P.S_safe)
    dom = (0 <= vf, vf <= vmax, 0 <= vl, vl <= vmax)
    b_f, b_l = P.types[f_type].decel, P.types[l_type].decel
    i0 = sh.inv(ar, P, f_type, l_type, g, vf, vl, rule)
    names = ("g", "v_f", "v_l")
    out = [Claim("handback.accepts", (), dom + (i0,),
                 (z3.Not(sh.safe_step(ar, P, f_type, l_type, g, vf, vl, _q(-b_f), rule)),), (), names)]
    if b_f <= b_l:
        final = g + vl * vl / (2 * _q(b_l)) - vf * vf / (2 * _q(b_f))
        out.append(Claim("handback.tight", (), dom + (z3.Not(i0), g >= S), (final >= S,), (), names))
    return out


ROOM_NAMES = ("t0_l", "x_l", "v_l", "a_l", "t0_f", "x_f", "v_f", "a_f", "lo", "hi", "t", "a_b", "a", "s")


def quad_fact(ar: SymArith, c: tuple[z3.ArithRef, ...], d: z3.ArithRef | None, tau: z3.ArithRef
              ) -> z3.BoolRef:
    """quad_ge0(c, d) ∧ τ in [0, d] ⇒ c0 + c1 τ + c2 τ² ≥ 0 (proved over variables, so
    every instance holds)."""
    inside = [0 <= tau] + ([] if d is None else [tau <= d])
    return z3.Implies(z3.And(sh.quad_ge0(ar, *c, d), *inside), c[0] + c[1] * tau + c[2] * tau * tau >= 0)


def room_claims(P: Params, f_type: str, l_type: str, rule: Rule) -> list[Claim]:
    """room_ge with spacing s ≥ S on [lo, hi] (and [lo, ∞)) ∧ t in it ∧ v_f(t), v_l(t) in
    [0, v_max] ∧ −b_f ≤ a ≤ a_b ≤ A_f ⇒ Safe_ρ(g(t), v_f(t), v_l(t), a): the closed form
    (``quad_fact``), the quadratics equal g(t) − s and g(t) − s − D_ρ at τ = t − lo, and
    the pointwise Room_ρ(a_b) ⇒ Safe_ρ(a)."""
    ar = SymArith([])
    t0l, xl, vl, al, t0f, xf, vf, af, lo, hi, t, ab, a, sp = z3.Reals(" ".join(ROOM_NAMES))
    G, VF, VL = z3.Reals("g_t v_f_t v_l_t")
    lead, follow = Piece(t0l, None, xl, vl, al), Piece(t0f, None, xf, vf, af)
    L_l, vmax, S, ft = _q(P.types[l_type].length), _q(P.v_max), _q(P.S_safe), P.types[f_type]
    defs = (G == lead.position(ar, t) - L_l - follow.position(ar, t), VF == follow.speed(ar, t),
            VL == lead.speed(ar, t))
    point = (0 <= VF, VF <= vmax, 0 <= VL, VL <= vmax, S <= sp,
             _q(-ft.decel) <= ab, ab <= _q(ft.accel), _q(-ft.decel) <= a, a <= ab)
    goal = (z3.Not(sh.safe_step(ar, P, f_type, l_type, G, VF, VL, a, rule)),)
    r2 = Lemma("Room_rho(a_b) => Safe_rho(a)", point,
               z3.Implies(sh.room_ok(ar, P, f_type, l_type, G, VF, VL, ab, rule),
                          sh.safe_step(ar, P, f_type, l_type, G, VF, VL, a, rule)),
               (both(ab <= 0), both(a <= -sh.b_prime(P, f_type, l_type, rule))))
    gq, hq = sh.room_coeffs(ar, P, lead, follow, L_l, lo, f_type, l_type, ab, sp, rule)
    tau = t - lo
    room_d = sh.room_distance(ar, P, f_type, l_type, VF, VL, ab, rule)
    ident = Lemma("quadratics at t", defs, z3.And(gq[0] + gq[1] * tau + gq[2] * tau * tau == G - sp,
                                                  hq[0] + hq[1] * tau + hq[2] * tau * tau == G - sp - room_d))
    # The composition sees the coefficients, τ, d and D_ρ(v_f(t), v_l(t)) as variables.
    coeffs, (T, D, RD) = z3.Reals("G0 G1 G2 H0 H1 H2"), z3.Reals("T D RD")
    out, (c0, c1, c2, dd, tt) = [], z3.Reals("c0 c1 c2 dd tt")
    for kind, d, extra in (("room.finite", hi - lo, (t <= hi,)), ("room.tail", None, (hi == lo,))):
        dv, rest, hi_ = (None, ((tt, tau),), None) if d is None else (dd, ((tt, tau), (dd, d)), hi)
        generic = Lemma(f"closed form ({kind})", (), quad_fact(ar, (c0, c1, c2), dv, tt))
        inst_g, inst_h = (Lemma(f"closed form at t ({w})", (), quad_fact(ar, q, d, tau), (),
                                (generic, tuple(zip((c0, c1, c2), q, strict=True)) + rest))
                          for w, q in (("gap", gq), ("room", hq)))
        room = sh.room_ge(ar, P, lead, follow, L_l, lo, hi_, f_type, l_type, ab, sp, rule)
        abstract = (tuple(zip((*gq, *hq), coeffs, strict=True)) + ((tau, T), (room_d, RD))
                    + (() if d is None else ((d, D),)))
        links = (T == tau,) + (() if d is None else (D == d,))
        out.append(Claim(kind, defs, point + (lo <= t, room) + extra, goal, (inst_g, inst_h, ident, r2),
                         ROOM_NAMES, abstract, links))
    return out


def values(m: z3.ModelRef, names: list[str]) -> dict[str, Fraction]:
    """A model's values as rationals (an algebraic number: a 20-digit approximation)."""
    vs = {n: m.eval(z3.Real(n), model_completion=True) for n in names}
    vs = {n: v.approx(20) if z3.is_algebraic_value(v) else v for n, v in vs.items()}
    return {n: Fraction(v.numerator_as_long(), v.denominator_as_long()) for n, v in vs.items()}


def recheck(P: Params, f_type: str, l_type: str, rule: Rule, kind: str,
            vals: dict[str, Fraction]) -> tuple[bool, str]:
    """Exact re-check of a model: the hypotheses through the shield's own code over
    rationals, then the violation on the computed motion of the step (the leader
    braking at b_l).  (confirmed, note)."""
    ex = ExactArith()
    n = ex.num
    try:
        if kind.startswith("room"):
            return _recheck_room(P, f_type, l_type, rule, kind, vals)
        g, vf, vl = n(vals["g"]), n(vals["v_f"]), n(vals["v_l"])
        if not all(0 <= vals[k] <= P.v_max for k in ("v_f", "v_l")):
            return False, "speed outside [0, v_max]"
        if kind == "handback.tight":
            b_f, b_l = P.types[f_type].decel, P.types[l_type].decel
            end = vals["g"] + vals["v_l"] ** 2 / (2 * b_l) - vals["v_f"] ** 2 / (2 * b_f)
            ok = not sh.inv(ex, P, f_type, l_type, g, vf, vl, rule) and min(vals["g"], end) >= P.S_safe
            return ok, f"outside Inv, both braking to rest leave {float(end):.6f} m"
        if not sh.inv(ex, P, f_type, l_type, g, vf, vl, rule):
            return False, "start state not in Inv"
        if kind == "handback.accepts":
            ok = not sh.safe_step(ex, P, f_type, l_type, g, vf, vl, n(-P.types[f_type].decel), rule)
            return ok, "in Inv, the monitor refuses the response -b_f"
        a, reason = sh.command(ex, P, f_type, l_type, g, vf, vl, n(vals.get("a_p", 0)), rule)
        if kind.startswith("step.monitor") and reason is not None:
            return False, f"exact command takes the {reason} path"
        a = n(-P.types[f_type].decel) if kind.startswith("step.brake") else a
        for tv in (vals["t"], P.step):
            t = n(tv)
            xf, vft = sh.step_state(ex, P, n(0), vf, a, t)
            xl, vlt = sh.step_state(ex, P, g, vl, n(-P.types[l_type].decel), t)
            gap, at = xl - xf, f"at t = {float(tv)} (gap {float(xl - xf):.6f}, a = {float(a):.6f})"
            if kind.endswith("gap") and ex.lt(gap, n(P.S_safe)):
                return True, f"gap < S {at}"
            if kind.endswith("inv") and not sh.inv(ex, P, f_type, l_type, gap, vft, vlt, rule):
                return True, f"Inv fails {at}"
        return False, "the exact motion keeps the conclusion"
    except Undecided as e:
        return False, f"undecided: {e}"


def _recheck_room(P: Params, f_type: str, l_type: str, rule: Rule, kind: str,
                  vals: dict[str, Fraction]) -> tuple[bool, str]:
    ex = ExactArith()
    v = {k: ex.num(x) for k, x in vals.items()}
    lead = Piece(v["t0_l"], None, v["x_l"], v["v_l"], v["a_l"])
    follow = Piece(v["t0_f"], None, v["x_f"], v["v_f"], v["a_f"])
    L_l, t, ft = ex.num(P.types[l_type].length), v["t"], P.types[f_type]
    hi = v["hi"] if kind == "room.finite" else None
    vf_t, vl_t = follow.speed(ex, t), lead.speed(ex, t)
    g_t = lead.position(ex, t) - L_l - follow.position(ex, t)
    hyp = (sh.room_ge(ex, P, lead, follow, L_l, v["lo"], hi, f_type, l_type, v["a_b"], v["s"], rule)
           and vals["lo"] <= vals["t"] and (hi is None or vals["t"] <= vals["hi"])
           and all(0 <= x.lo and x.hi <= P.v_max for x in (vf_t, vl_t))
           and -ft.decel <= vals["a"] <= vals["a_b"] <= ft.accel and vals["s"] >= P.S_safe)
    if not hyp:
        return False, "hypotheses fail exactly"
    ok = not sh.safe_step(ex, P, f_type, l_type, g_t, vf_t, vl_t, v["a"], rule)
    return ok, "room_ge holds but Safe_rho fails at t" if ok else "Safe_rho holds exactly"


def discharge(claim: Claim, rlimit: int, seed: int, done: dict[int, str]
              ) -> tuple[str, z3.ModelRef | None, str]:
    """unsat / sat (with the direct query's model) / unknown, and a note.  An unsat
    counts only if the hypotheses themselves are satisfiable (not vacuous)."""
    failed, known = [], {f.get_id() for f in claim.defs + claim.hyps}
    for lm in claim.lemmas:
        if id(lm) not in done:
            done[id(lm)] = lm.prove(rlimit, seed)
        # A conclusion is only a consequence where the lemma's premises hold.
        r = done[id(lm)] if {p.get_id() for p in lm.premises} <= known else "used outside its premises"
        if r != "unsat":
            failed.append(f"lemma '{lm.name}' {r}")
    r, m = "unknown", None
    if not failed:
        r, _ = solve(claim.composition(), rlimit, seed, linear=True)
        if r != "unsat":
            failed.append(f"composition {r}")
    if r != "unsat":
        r, m = solve([*claim.defs, *claim.hyps, *claim.goal], rlimit, seed)
        failed.append(f"direct query {r}")
    if r == "unsat":
        w, _ = solve([*claim.defs, *claim.hyps], rlimit, seed)
        if w != "sat":
            return "unknown", None, f"hypotheses not shown satisfiable ({w}): vacuous?"
    return r, m, "; ".join(failed)


def prove_shield(P: Params = DEFAULT, rule: Rule = SOUND, rlimit: int = RLIMIT, seed: int = 0,
                 parts: tuple[str, ...] = PARTS, pairs: tuple[tuple[str, str], ...] = PAIRS) -> list[dict]:
    """One entry per (part, type pair): ``{"id": "shield", "detail", "traffic": "braking",
    "status", "seconds", "part", "follower", "leader", "values", "note"}``.  ``proved`` when
    every claim of the entry is unsat; ``counterexample`` when a model of one of them is
    re-checked exactly (``values``: that state, rationals as strings); else ``unknown``."""
    out: list[dict] = []
    for f_type, l_type in pairs:
        t0 = time.perf_counter()
        claims = step_claims(P, f_type, l_type, rule) if any(p.startswith("step") for p in parts) else {}
        claims["handback"] = handback_claims(P, f_type, l_type, rule)
        claims["room"] = room_claims(P, f_type, l_type, rule)
        build = time.perf_counter() - t0
        done: dict[int, str] = {}
        for part in parts:
            t1 = time.perf_counter()
            status, vals, notes = "proved", None, []
            for claim in claims[part]:
                r, m, note = discharge(claim, rlimit, seed, done)
                if r == "unsat":
                    continue
                if r == "sat":
                    cand = values(m, list(claim.names))
                    confirmed, why = recheck(P, f_type, l_type, rule, claim.kind, cand)
                    if confirmed:
                        status, vals, notes = "counterexample", {k: str(x) for k, x in cand.items()}, [why]
                        break
                    note += f" (model not confirmed: {why})"
                status = "unknown"
                notes.append(f"{claim.kind}: {note}")
            secs = time.perf_counter() - t1 + (build if part == parts[0] else 0)
            out.append({"id": "shield", "detail": f"{part}: {f_type} behind {l_type}", "traffic": "braking",
                        "status": status, "seconds": round(secs, 3), "part": part,
                        "follower": f_type, "leader": l_type, "claims": [c.kind for c in claims[part]],
                        "values": vals, "note": "; ".join(notes)})
    return out
