"""Seeded mutants of ``reference`` and of the verifier, made by AST mutation of the source.

A mutant is a name, one or more ``Edit``s (``verify.mutation``: an operator at the
k-th matching site of one function of any module of ``strategies`` or ``verify``)
and what kills it.  ``applied(m)`` runs the mutated code in this process for the
duration of a ``with`` block: every reference to the mutated function — the
symbolic exploration of ``verify.core.engine``, the exact re-check of ``verify.core.recheck``,
methods of ``Ctx`` — then runs the mutant, so the proof and the re-check of a
counterexample agree; the original code is restored on exit.  The proof runs in this
process (``workers=1``): spawned workers would import the original code.

Two kinds:

* **controller mutants** (``shapes`` set) — a fault of ``reference``.  Killed when
  ``prove("reference", shape_list=its shapes)`` reports any obligation not ``proved``
  (counterexample or unknown; both are counted): ``run``, ``benchmarks/mutants.py``.
* **verifier mutants** (``tests`` set) — a fault of the proof machinery itself (a rule
  of ``verify.core.rules``, the re-check, an obligation, the plan check's interval
  test, the domain).  A proof of ``reference`` cannot see them (it may only get
  *easier*), so they are killed by the say-no tests named in ``tests`` (functions of
  ``tests/test_core_rules.py`` and ``tests/test_core_obligations.py``): at least one
  of them must fail with the mutant applied (``tests/test_core_mutants.py``, in the
  default run).
"""

from __future__ import annotations

import time
from contextlib import AbstractContextManager
from dataclasses import dataclass

from .mutation import HIT, Edit, Hits, mutated_source
from .mutation import applied as applied_edits

__all__ = ["BY_NAME", "CONTROLLER", "HIT", "MUTANTS", "VERIFIER", "Edit", "Hits", "Mutant", "Outcome",
           "applied", "mutated_source", "run"]


@dataclass(frozen=True)
class Mutant:
    name: str
    edits: tuple[Edit, ...]
    shapes: tuple[int, ...]  # indices into verify.core.domain.shapes() where the code is reached
    what: str
    expect: str = ""  # the obligation expected to catch it
    equivalent: str = ""  # why no obligation can catch it (then it does not count)
    tests: tuple[str, ...] = ()  # verifier mutants: the say-no tests that must catch it

    @property
    def verifier(self) -> bool:
        return bool(self.tests)


def applied(m: Mutant) -> AbstractContextManager[Hits]:
    """Run the mutant's code inside the block (in this process); restore afterwards."""
    return applied_edits(m.name, m.edits)


# --------------------------------------------------------------------------------------
# The catalogue of controller mutants.  Shapes (verify.core.domain.shapes()): 0 R=CAV p=CAV
# alone; 1 with p+1 CAV; 3 R=CAV p=CAT alone; 4 with p+1 CAV; 6 R=CAT p=CAT alone; 9 R=CAT p=CAV alone (lane
# change, no neighbours); 10 with q+1; 11 with q; 45 R=CAV p=CAV with p−1 CAV; the gaps of gap.accept:
# 63 R=CAV alone, 64 R=CAV with a CAV follower, 66 with a CAV leader.
# See benchmarks/mutants.py for the kill rate.
#
# A fault in the case formulas behind reference's plan check is masked by design: the
# check rejects the bad plan and reference falls back, safely.  Such a mutant is not a
# fault of the controller's safety, so each case-logic fault appears as its ``nocheck.``
# twin (the same edit with the plan check removed): that tests the proofs see the
# fault itself.  Mutants equivalent for the proofs are run and reported, but carry the
# reason in ``equivalent`` and do not count in the score.

C, S_, K, A = (f"mergeproof.strategies.{m}" for m in ("cases", "safety", "controllers", "accept"))


def _e(module: str, function: str, op: str, k: int = 0, old: str = "", new: str = "") -> Edit:
    return Edit(module, function, op, k, old, new)


NO_CHECK = _e(K, "case_logic", "drop", old="for name, cond in conditions(ar, P, plan)")


def _nocheck(name: str, edit: Edit, shapes: tuple[int, ...], what: str, expect: str) -> Mutant:
    return Mutant(f"nocheck.{name}", (NO_CHECK, edit), shapes, f"{what}, no plan check", expect)


CONTROLLER: tuple[Mutant, ...] = (
    # ---- the reference's own plan check (safety.py, controllers.decide) ----------------
    Mutant("safety.drop_actuation", (_e(S_, "conditions", "drop", old="yield (f'actuation:"),),
           (1,), "plan check forgets actuation", "actuation"),
    Mutant("safety.drop_speed", (_e(S_, "conditions", "drop", old="yield (f'speed:"),),
           (1,), "plan check forgets planned speeds", "speed"),
    Mutant("safety.drop_speed_merge", (_e(S_, "conditions", "drop", old="yield ('speed.merge'"),),
           (0, 1), "plan check forgets v_merge in [v_min, v_max]",
           equivalent="on ramp-adjust paths v_merge = v_p lies in [v_min, v_max] by the domain; on the "
                      "lane-change paths R merges at a speed the formulas bound"),
    Mutant("safety.drop_lane_end", (_e(S_, "conditions", "drop", old="yield ('lane.end'"),),
           (0,), "plan check forgets the end of the acceleration lane", "lane.end"),
    # Both appends: Room_ρ implies the gap, so dropping the gap check alone is equivalent.
    Mutant("safety.drop_gaps", (_e(S_, "conditions", "drop", old="yield (f'gap:"),
                                _e(S_, "conditions", "drop", old="yield (f'room:")),
           (45,), "plan check forgets every gap and its room", "gap.continuous: a held p closes on p-1"),
    Mutant("safety.gap_length_follower",
           (_e(S_, "pair_holds", "sub", old="ar.num(P.types[lv.vtype].length)",
               new="ar.num(P.types[fv.vtype].length)"),),
           (4,), "gap check measures with the follower's length (swaps L_CAT and L_CAV)", "gap.continuous"),
    Mutant("safety.no_margin",
           (_e(S_, "spacing", "sub", old="P.S_safe + P.plan_margin / 2", new="P.S_safe"),),
           (1,), "gaps checked against S_safe instead of S_safe + margin",
           equivalent="the proofs are against S_safe; the margin absorbs the replay's tracking error"),
    Mutant("safety.lane_end_no_step",
           (_e(S_, "conditions", "sub", old="xm + vm * ar.num(P.step)", new="xm"),),
           (0,), "lane end without the one-step slack",
           equivalent="lane.end is x_merge <= L_b; the slack is for the replay's discrete lane change"),
    Mutant("safety.speed_lt_vmax", (_e(S_, "conditions", "flip", k=3),),
           (1,), "speed check v < v_max instead of v <= v_max", equivalent="stricter than the obligation"),
    Mutant("safety.speed_swap_zero", (_e(S_, "conditions", "swap", k=2),),
           (0,), "speed check 0 <= v becomes v <= 0", "vacuity: no plan passes, every case unreachable"),
    Mutant("safety.decel_x5",
           (_e(S_, "conditions", "sub", old="ar.num(-vt.decel)", new="ar.num(-5 * vt.decel)"),),
           (1,), "actuation check allows five times the deceleration", "actuation"),
    Mutant("controllers.no_plan_check", (NO_CHECK,), (0, 1), "reference commits without its plan check",
           "lane.end / gap: the printed formulas are not enough"),
    # ---- fallback (controllers.py): not covered by the plan check ----------------------
    Mutant("fallback.halve_decel", (_e(K, "fallback", "sub", old="-b", new="-(b * ar.num(1 / 2))"),),
           (0,), "fallback brakes at half the rate it planned for", "lane.end: R never comes to rest"),
    Mutant("fallback.decel_x5", (_e(K, "fallback", "sub", old="ar.num(P.fallback_decel)",
                                    new="ar.num(5 * P.fallback_decel)"),),
           (0,), "fallback brakes at 5 m/s^2", "actuation"),
    Mutant("fallback.brake_too_long", (_e(K, "fallback", "sub", old="ar.div(R.v, b, 'fallback')",
                                          new="2 * ar.div(R.v, b, 'fallback')"),),
           (0,), "fallback keeps braking past standstill", "speed"),
    Mutant("fallback.room_flip", (_e(K, "fallback", "swap", k=0),),
           (0,), "fallback brakes comfortably exactly where it has no room to",
           "lane.end: its brake point lies before t = 0"),
    # ---- gap.accept (accept.py): its own checks of the gap -----------------------------
    Mutant("accept.no_follower_check",
           (_e(A, "accept", "sub", old="((lv, vp), (vp, fv))", new="((lv, vp),)"),),
           (64,), "gap.accept checks the gap's leader only", "gap.merge / gap.continuous: the follower"),
    Mutant("accept.v_star_below_vmin",
           (_e(A, "accept", "sub", old="ar.max(v_min, lead.v - tie)", new="lead.v"),),
           (66,), "gap.accept matches a leader slower than v_min", "speed: R merges below v_min (Eq 15)"),
    Mutant("accept.merge_at_lane_start",
           (_e(A, "accept", "sub", old="t_n + ar.div(v_min - R.v, a_R, '(13)')", new="t_n"),),
           (63,), "gap.accept merges on reaching the lane, at any speed", "speed: v_merge below v_min"),
    _nocheck("accept.top_speed_past_lane_end",
             _e(A, "top_speed", "sub", old="x.c(P.L_b - P.plan_margin)", new="x.c(P.L_b + 20)"), (63,),
             "gap.accept's top speed (Ref-17, Ref-19) leaves no room to stop before L_b", "lane.end"),
    # ---- the case logic (cases.py) not masked by the plan check -------------------------
    Mutant("ramp.drop_require_vp_gt_v0", (_e(C, "ramp_adjust", "drop", old="x.require(ar.lt(v0, v_R)"),),
           (0,), "ramp_adjust without Ref-8's v_p > v0", "defined (division by zero in Eq (24))"),
    Mutant("ramp.D_le", (_e(C, "ramp_adjust", "flip", k=1),),
           (0,), "ramp.D>0 becomes D >= 0", "defined (2 D = 0 divides)"),
    Mutant("ramp.x_merge_half", (_e(C, "ramp_adjust", "sub", old="2 * a_adj", new="4 * a_adj"),),
           (0,), "Eq (24) halves the merge distance", "lane.end / gap.merge from R's own trajectory"),
    Mutant("ramp.drop_pp1_from_plan", (_e(C, "ramp_adjust", "drop", old="vehicles.append(planned(pp1"),),
           (1,), "p+1 left out of the plan", "gap.continuous: p+1 checked at its own speed"),
    Mutant("ramp.drop_pm1_from_plan", (_e(C, "ramp_adjust", "drop", old="vehicles.append(planned(nb.pm1"),),
           (45,), "Ref-7 dropped: p-1 left out of the speed-regulation plan",
           "gap.continuous: p-1 checked at its own speed"),
    Mutant("lc.drop_require_upstream", (_e(C, "lane_change", "drop", old="x.require(ar.lt(zero, S_p)"),),
           (10,), "lane change without p upstream of the lane", "defined (t_lc = 0 divides in Eq (4))"),
    Mutant("lc.length_q_as_R", (_e(C, "lane_change", "sub", old="x.length(q)", new="x.length(nb.R)"),),
           (11,), "Eq (6) with L_CAT for L_q", equivalent="more conservative: a longer q"),
    # ---- case-logic faults, with the plan check removed (see above) ---------------------
    _nocheck("ramp.drop_S_in_D", _e(C, "ramp_adjust", "sub", old="x.space(R, p, v_R)", new="x.c(0)", k=0),
             (0,),
             "Eq (27) without its spacing", "gap.merge / gap.continuous"),
    _nocheck("ramp.drop_min_amax", _e(C, "ramp_adjust", "keep0", k=1), (0,),
             "a' not capped by R's maximum acceleration", "actuation"),
    _nocheck("ramp.halve_decel_pp1", _e(C, "ramp_adjust", "sub", old="-d", new="-x.half(d)"), (1,),
             "p+1 brakes at half Eq (30)", "gap.merge / gap.continuous"),
    _nocheck("ramp.length_p_as_R", _e(C, "ramp_adjust", "sub", old="x.length(p)", new="x.length(R)"), (3,),
             "Eq (27) with L_R = L_CAV for L_p = L_CAT", "gap.merge / gap.continuous"),
    _nocheck("ramp.drop_ref5_max", _e(C, "ramp_adjust", "keep0", k=2), (1,),
             "Ref-5 dropped: p+1 may end faster than R", "gap.continuous"),
    # The plan check re-derives lane.end from the planned (late) merge instant and refuses.
    _nocheck("ramp.merge_instant_late",
             _e(C, "ramp_adjust", "sub", old="planned(R, 'ramp', x.ramp_profile(R, t_n, a_adj, t_r), "
                                                 "t_r, 'outer')",
                new="planned(R, 'ramp', x.ramp_profile(R, t_n, a_adj, t_r), t_r + x.c(1), 'outer')"), (0,),
             "R changes lanes 1 s after t_merge", "lane.end / gap.merge at R's lane change"),
    _nocheck("lc.shift_t_lc",
             _e(C, "lane_change", "sub", old="planned(p, 'outer', x.const(p), t_lc, 'inner')",
                new="planned(p, 'outer', x.const(p), t_lc + x.c(1), 'inner')"), (10,),
             "p changes lanes 1 s late", "gap.lane_change / gap.continuous"),
    _nocheck("lc.drop_S_in_4", _e(C, "lane_change", "sub", old="S_qp", new="x.c(0)", k=1), (10,),
             "Eq (4) without its spacing", "gap.lane_change"),
    _nocheck("lc.halve_decel_qp1", _e(C, "lane_change", "sub", old="-d", new="-x.half(d)"), (10,),
             "q+1 brakes at half Eq (4)", "gap.lane_change / gap.continuous"),
    _nocheck("lc.drop_ref2_max", _e(C, "lane_change", "keep0", k=0), (10,),
             "Ref-2 dropped: q+1 may end faster than p", "gap.continuous"),
)


# ---- verifier mutants ---------------------------------------------------------------
# Each is a fault an independent review found that left every default test green.
R_, RC, OB = (f"mergeproof.verify.core.{m}" for m in ("rules", "recheck", "obligations"))
KN, DM = "mergeproof.strategies.kinematics", "mergeproof.strategies.domain"


def _v(name: str, edit: Edit, what: str, *tests: str) -> Mutant:
    return Mutant(name, (edit,), (), what, tests=tests)


VERIFIER: tuple[Mutant, ...] = (
    _v("recheck.confirms_every_model",
       _e(RC, "violation", "first", new="return Verdict(True, 0.0, 'mutant: every model confirmed')"),
       "the exact re-check confirms every model", "test_recheck_refuses_another_path",
       "test_recheck_refuses_a_state_without_plan", "test_recheck_refuses_without_violating_instant",
       "test_finish_refuses_an_unconfirmed_model"),
    _v("rules.unknown_is_unsat", _e(R_, "answer", "sub", old="r == z3.unsat", new="r != z3.sat"),
       "z3's unknown read as unsat", "test_unknown_stays_unknown"),
    _v("rules.unknown_is_proved", _e(R_, "finish", "sub", old="r == 'unsat'", new="r != 'sat'"),
       "a solver unknown counted as proved", "test_unknown_stays_unknown"),
    _v("rules.any_hypothesis", _e(R_, "Facts.admits", "first", new="return True"),
       "a slice may assume formulas that are not the path's", "test_refute_refuses_foreign_hypotheses"),
    _v("rules.defined_assumes_itself",
       _e(R_, "Facts.__init__", "sub", old="(sc.cond for sc in pr.side) if side else ()",
          new="(sc.cond for sc in pr.side)"),
       "the defined obligation may assume the side conditions it is to prove",
       "test_refute_refuses_foreign_hypotheses"),
    _v("rules.fallback_exit_unknown_ignored", _e(R_, "full", "drop", old="worst = r"),
       "fallback rule: an exit z3 gave up on counts as refuted", "test_fallback_rule"),
    _v("rules.closed_form_no_premise", _e(R_, "closed_form", "drop", old="if not premise(sar, P)"),
       "closed form proves gap >= check spacing without asking spacing >= S_safe",
       "test_closed_form_asserts_its_premise"),
    _v("rules.closed_cover_no_premise", _e(R_, "closed_cover", "drop", old="if not premise(sar, P)"),
       "the one-query closed form proves gap >= check spacing without asking spacing >= S_safe",
       "test_closed_cover_needs_the_plan_check_itself"),
    _v("rules.entailing_any_guard",
       _e(R_, "entailing", "sub", old="guard.get_id() not in facts.ids", new="False"),
       "a window check read off a formula that is not a guard of the path",
       "test_closed_cover_needs_the_plan_check_itself"),
    _v("rules.entailing_any_window", _e(R_, "entailing", "sub", old="window.get_id() in ws", new="True"),
       "a guard's N taken to entail a window check that is not among its conjuncts",
       "test_closed_cover_needs_the_plan_check_itself"),
    _v("rules.entails_or_any",
       _e(R_, "entails", "sub", old="all", new="any"),  # the first: a disjunction's
       "a disjunction taken to entail what one of its disjuncts entails",
       "test_entails_is_and_or_reasoning_only"),
    _v("rules.instantiated_any_interval",
       _e(R_, "instantiated", "sub", old="same_interval(strong, weak)", new="True"),
       "a weaker instance read off a stronger one's predicate on another interval",
       "test_entails_is_and_or_reasoning_only"),
    _v("rules.instantiated_trusts_any_finding",
       _e(R_, "instantiated", "sub", old="proved.status != 'proved'", new="proved.status == 'nonsense'"),
       "a weaker instance derived from a stronger one that was not proved",
       "test_instantiated_needs_a_proof_that_implies"),
    _v("rules.instantiated_everywhere",
       _e(R_, "instantiated", "sub", old="z3.Implies(z3.And(*interval_of(strong, t)), strong.holds(sar, t))",
          new="strong.holds(sar, t)"),
       "the stronger instance assumed outside its interval", "test_instantiated_needs_a_proof_that_implies"),
    _v("obligations.gap_follower_length",
       _e(OB, "gap", "sub", old="P.types[lead.vtype].length", new="P.types[follow.vtype].length"),
       "gap measured with the follower's length", "test_checks_catch_gap_merge",
       "test_checks_catch_gap_lane_change", "test_checks_catch_gap_continuous"),
    _v("obligations.skip_unplanned_pairs",
       _e(OB, "checks", "sub", old="va.id not in planned and vb.id not in planned",
          new="va.id not in planned or vb.id not in planned"),
       "gap.continuous skips every pair with an unplanned vehicle", "test_checks_catch_gap_continuous"),
    _v("safety.nonempty_flipped", _e(S_, "pair_holds", "sub", old="ar.lt(lo, hi)", new="ar.lt(hi, lo)"),
       "plan check: a pair's interval counts as empty when it is not",
       "test_plan_check_rejects_a_violated_pair"),
    _v("kinematics.empty_flipped", _e(KN, "windows", "sub", old="ar.lt(c1, c0)", new="ar.lt(c0, c1)"),
       "gaps_hold: a piece pair's interval counts as empty when it is not",
       "test_plan_check_rejects_a_violated_pair"),
    _v("safety.nonempty_unbounded_flipped",
       _e(S_, "pair_holds", "sub", old="ar.le(lo, lo)", new="ar.lt(lo, lo)"),
       "plan check: an unbounded pair interval counts as empty", "test_plan_check_rejects_a_violated_pair"),
    _v("kinematics.empty_unbounded_flipped",
       _e(KN, "windows", "sub", old="ar.not_(ar.le(c0, c0))", new="ar.le(c0, c0)"),
       "gaps_hold: an unbounded piece pair interval counts as empty",
       "test_plan_check_rejects_a_violated_pair"),
    _v("domain.R_x_one_metre", _e(DM, "Domain", "default", old="R_x", new="(F(-2), F(-1))"),
       "the domain's R_x narrowed to one metre", "test_domain_edges_are_inside"),
)
MUTANTS = CONTROLLER + VERIFIER
BY_NAME = {m.name: m for m in MUTANTS}


@dataclass
class Outcome:
    name: str
    killed: bool
    counterexample: int
    unknown: int
    failing: list[tuple[str, tuple[str, ...], str]]  # (obligation, path, status)
    hits: int
    seconds: float
    crash: str = ""


def run(m: Mutant, timeout_ms: int = 10_000, obligation: str | None = None,
        shape_list: list | None = None) -> tuple[Outcome, dict]:
    """Prove ``reference`` with a controller mutant applied on its shapes (in this process)."""
    from .core.domain import shapes
    from .prove import prove

    if m.verifier and shape_list is None:
        raise ValueError(f"{m.name} is a verifier mutant: its say-no tests kill it, not a proof")
    todo = shape_list if shape_list is not None else [shapes()[i] for i in m.shapes]
    t0 = time.perf_counter()
    with applied(m) as hits:
        report, _ = prove("reference", shape_list=todo, workers=1, timeout_ms=timeout_ms,
                          obligation=obligation)
    bad = [(e["id"], tuple(e["path"]), e["status"]) for e in report["obligations"] if e["status"] != "proved"]
    s = report["summary"]
    out = Outcome(m.name, bool(bad), s["counterexample"], s["unknown"], bad, hits.count["hit"],
                  time.perf_counter() - t0)
    return out, report
