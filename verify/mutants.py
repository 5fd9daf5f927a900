"""Seeded mutants of the ``reference`` controller, made by AST mutation of its source.

A mutant is a name, the shapes on which its mutated code is reached, and one or more
``Edit``s: an operator applied to the k-th matching site of one function of
``strategies/cases.py``, ``strategies/safety.py`` or ``strategies/controllers.py``.
``applied(m)`` parses the module's source, mutates the function's syntax tree,
compiles the whole mutated module into a fresh ``types.ModuleType`` and, for the
duration of the ``with`` block, gives the *original* function object the mutated
code object (``__code__``).  Every reference to that function — ``verify.engine``'s
``decide_or_fallback``, ``verify.recheck``'s ``plan_for`` / ``conditions``, methods of
``Ctx`` — then runs the mutant, so the symbolic exploration and the exact re-check
of a counterexample agree; the original code is restored on exit.  The proof runs
in this process (``workers=1``): spawned workers would import the original code.

Each mutated site is wrapped in ``__mutant_hit__(…)`` (a counter put in the module's
globals while the mutant is applied), so a surviving mutant can be told apart from a
mutant whose code the chosen shapes never reach.

A mutant is *killed* when ``prove("reference", shape_list=its shapes)`` reports any
obligation not ``proved`` (counterexample or unknown; both are counted).
"""

from __future__ import annotations

import ast
import importlib
import inspect
import time
import types
from collections import Counter
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field

HIT = "__mutant_hit__"
MODULES = ("strategies.cases", "strategies.safety", "strategies.controllers")


# --------------------------------------------------------------------------------------
# Operators.  Each edits the k-th (0-based) matching site of one function.


@dataclass(frozen=True)
class Edit:
    """``op`` at the ``k``-th site of ``module.function`` (``Class.method`` for methods).

    ops: ``flip`` (``.lt`` <-> ``.le``), ``swap`` (swap the two arguments of ``.lt``/``.le``),
    ``keep0``/``keep1`` (``.max``/``.min`` call -> its first / second argument),
    ``drop`` (the statement whose source starts with ``old`` -> nothing),
    ``sub`` (the expression whose source is exactly ``old`` -> ``new``).
    """

    module: str
    function: str
    op: str
    k: int = 0
    old: str = ""
    new: str = ""


def _hit(node: ast.expr) -> ast.expr:
    return ast.Call(ast.Name(HIT, ast.Load()), [node], [])


class _Mutator(ast.NodeTransformer):
    """Post-order walk: sites are counted in source order of their last token."""

    def __init__(self, e: Edit) -> None:
        self.e = e
        self.seen = 0
        self.done = False

    def _mine(self) -> bool:
        mine = self.seen == self.e.k
        self.seen += 1
        return mine

    def visit(self, node: ast.AST) -> ast.AST:
        node = self.generic_visit(node)
        if self.done or not isinstance(node, ast.expr):
            return node
        op = self.e.op
        if op == "sub":
            if isinstance(node, ast.Name) and not isinstance(node.ctx, ast.Load):
                return node
            if ast.unparse(node) == self.e.old and self._mine():
                self.done = True
                return _hit(ast.parse(self.e.new, mode="eval").body)
            return node
        if not (isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) and len(node.args) == 2):
            return node
        f = node.func
        if op in ("flip", "swap") and f.attr in ("lt", "le") and self._mine():
            self.done = True
            if op == "flip":
                f.attr = "le" if f.attr == "lt" else "lt"
            else:
                node.args = node.args[::-1]
            return _hit(node)
        if op in ("keep0", "keep1") and f.attr in ("max", "min") and self._mine():
            self.done = True
            return _hit(node.args[0 if op == "keep0" else 1])
        return node


def _drop(fn: ast.FunctionDef, e: Edit) -> tuple[bool, int]:
    """Replace the k-th statement whose source starts with ``e.old`` by a no-op."""
    seen = 0
    for node in ast.walk(fn):
        for name in ("body", "orelse", "finalbody"):
            stmts = getattr(node, name, None)
            if not isinstance(stmts, list):
                continue
            for i, st in enumerate(stmts):
                if isinstance(st, ast.stmt) and ast.unparse(st).startswith(e.old):
                    if seen == e.k:
                        stmts[i] = ast.Expr(_hit(ast.Constant(None)))
                        return True, seen + 1
                    seen += 1
    return False, seen


def _find(tree: ast.Module, qualname: str) -> ast.FunctionDef:
    body: list[ast.stmt] = tree.body
    parts = qualname.split(".")
    for i, part in enumerate(parts):
        for node in body:
            last = i == len(parts) - 1
            if last and isinstance(node, ast.FunctionDef) and node.name == part:
                return node
            if not last and isinstance(node, ast.ClassDef) and node.name == part:
                body = node.body
                break
        else:
            break
    raise LookupError(f"no function {qualname}")


def _resolve(ns: object, qualname: str) -> types.FunctionType:
    obj = ns
    for part in qualname.split("."):
        obj = inspect.getattr_static(obj, part) if isinstance(obj, type) else getattr(obj, part)
    if isinstance(obj, property):
        obj = obj.fget
    if isinstance(obj, (staticmethod, classmethod)):
        obj = obj.__func__
    return obj  # type: ignore[return-value]


def mutated_source(module: str, edits: tuple[Edit, ...]) -> str:
    """The mutated module's source (for reading a mutant; ``applied`` compiles the tree)."""
    return ast.unparse(_mutated_tree(module, edits))


def _mutated_tree(module: str, edits: tuple[Edit, ...]) -> ast.Module:
    mod = importlib.import_module(module)
    tree = ast.parse(inspect.getsource(mod))
    for e in edits:
        fn = _find(tree, e.function)
        if e.op == "drop":
            done, seen = _drop(fn, e)
        else:
            m = _Mutator(e)
            m.visit(fn)
            done, seen = m.done, m.seen
        if not done:
            raise LookupError(f"{e}: only {seen} matching sites")
    return ast.fix_missing_locations(tree)


# --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Mutant:
    name: str
    edits: tuple[Edit, ...]
    shapes: tuple[int, ...]  # indices into verify.domain.shapes() where the code is reached
    what: str
    expect: str = ""  # the obligation expected to catch it
    equivalent: str = ""  # why no obligation can catch it (then it does not count)


@dataclass
class Hits:
    count: Counter = field(default_factory=Counter)

    def __call__(self, v: object) -> object:
        self.count["hit"] += 1
        return v


@contextmanager
def applied(m: Mutant) -> Iterator[Hits]:
    """Run the mutant's code inside the block (in this process); restore afterwards."""
    hits = Hits()
    swaps: list[tuple[types.FunctionType, types.CodeType]] = []
    mods: list[types.ModuleType] = []
    try:
        for module in dict.fromkeys(e.module for e in m.edits):
            mine = tuple(e for e in m.edits if e.module == module)
            orig = importlib.import_module(module)
            fresh = types.ModuleType(module)
            fresh.__dict__.update(__package__=orig.__package__, __file__=orig.__file__, __name__=module)
            exec(compile(_mutated_tree(module, mine), f"<mutant {m.name}: {module}>", "exec"), fresh.__dict__)
            orig.__dict__[HIT] = hits
            mods.append(orig)
            for fname in dict.fromkeys(e.function for e in mine):
                old, new = _resolve(orig, fname), _resolve(fresh, fname)
                if old.__code__.co_freevars != new.__code__.co_freevars:
                    raise RuntimeError(f"{fname}: closure changed")
                swaps.append((old, old.__code__))
                old.__code__ = new.__code__
        yield hits
    finally:
        for fn, code in reversed(swaps):
            fn.__code__ = code
        for mod in mods:
            mod.__dict__.pop(HIT, None)


# --------------------------------------------------------------------------------------
# The catalogue.  Shapes (verify.domain.shapes()): 0 R=CAV p=CAV alone; 1 with p+1 CAV;
# 3 R=CAV p=CAT alone; 4 with p+1 CAV; 6 R=CAT p=CAT alone; 9 R=CAT p=CAV alone (lane
# change, no neighbours); 10 with q+1; 11 with q; 45 R=CAV p=CAV with p−1 CAV.
# See benchmarks/mutants.py for the kill rate.
#
# A fault in the case formulas behind reference's plan check is masked by design: the
# check rejects the bad plan and reference falls back, safely.  Such a mutant is not a
# fault of the controller's safety, so each case-logic fault appears as its ``nocheck.``
# twin (the same edit with the plan check removed): that tests the proofs see the
# fault itself.  Mutants equivalent for the proofs are run and reported, but carry the
# reason in ``equivalent`` and do not count in the score.

C, S_, K = "strategies.cases", "strategies.safety", "strategies.controllers"


def _e(module: str, function: str, op: str, k: int = 0, old: str = "", new: str = "") -> Edit:
    return Edit(module, function, op, k, old, new)


NO_CHECK = _e(K, "decide", "drop", old="for name, cond in conditions(ar, P, plan)")


def _nocheck(name: str, edit: Edit, shapes: tuple[int, ...], what: str, expect: str) -> Mutant:
    return Mutant(f"nocheck.{name}", (NO_CHECK, edit), shapes, f"{what}, no plan check", expect)


MUTANTS: tuple[Mutant, ...] = (
    # ---- the reference's own plan check (safety.py, controllers.decide) ----------------
    Mutant("safety.drop_actuation", (_e(S_, "conditions", "drop", old="out.append((f'actuation:"),),
           (1,), "plan check forgets actuation", "actuation"),
    Mutant("safety.drop_speed", (_e(S_, "conditions", "drop", old="out.append((f'speed:"),),
           (1,), "plan check forgets planned speeds", "speed"),
    Mutant("safety.drop_speed_merge", (_e(S_, "conditions", "drop", old="out.append(('speed.merge'"),),
           (0, 1), "plan check forgets v_merge in [v_min, v_max]",
           equivalent="on ramp-adjust paths v_merge = v_p lies in [v_min, v_max] by the domain; on the "
                      "lane-change paths R merges at a speed the formulas bound"),
    Mutant("safety.drop_lane_end", (_e(S_, "conditions", "drop", old="out.append(('lane.end'"),),
           (0,), "plan check forgets the end of the acceleration lane", "lane.end"),
    Mutant("safety.drop_gaps", (_e(S_, "conditions", "drop", old="out.append((f'gap:"),),
           (45,), "plan check forgets every gap", "gap.continuous: a held p closes on p-1"),
    Mutant("safety.gap_length_follower",
           (_e(S_, "conditions", "sub", old="ar.num(P.types[lv.vtype].length)",
               new="ar.num(P.types[fv.vtype].length)"),),
           (4,), "gap check measures with the follower's length (swaps L_CAT and L_CAV)", "gap.continuous"),
    Mutant("safety.no_margin",
           (_e(S_, "check_spacing", "sub", old="P.S_safe + P.plan_margin / 2", new="P.S_safe"),),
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
    Mutant("fallback.moving_flip", (_e(K, "fallback", "swap", k=0),),
           (0,), "fallback: 0 < v becomes v < 0", "lane.end: R at v >= 10 never brakes"),
    # ---- the case logic (cases.py) not masked by the plan check -------------------------
    Mutant("ramp.drop_require_vp_gt_v0", (_e(C, "ramp_adjust", "drop", old="x.require(ar.lt(v0, p.v)"),),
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
    Mutant("ramp.merge_instant_late", (_e(C, "ramp_adjust", "sub", old="planned(R, 'ramp', "
                                          "x.ramp_profile(R, t_n, a_adj, t_r), t_r, 'outer')",
                                          new="planned(R, 'ramp', x.ramp_profile(R, t_n, a_adj, t_r), "
                                          "t_r + x.c(1), 'outer')"),),
           (0,), "R changes lanes 1 s after t_merge", "lane.end / gap.merge at R's lane change"),
    Mutant("lc.drop_require_upstream", (_e(C, "lane_change", "drop", old="x.require(ar.lt(zero, S_p)"),),
           (10,), "lane change without p upstream of the lane", "defined (t_lc = 0 divides in Eq (4))"),
    Mutant("lc.length_q_as_R", (_e(C, "lane_change", "sub", old="x.length(q)", new="x.length(nb.R)"),),
           (11,), "Eq (6) with L_CAT for L_q", equivalent="more conservative: a longer q"),
    # ---- case-logic faults, with the plan check removed (see above) ---------------------
    _nocheck("ramp.drop_S_in_D", _e(C, "ramp_adjust", "sub", old="S", new="x.c(0)", k=0), (0,),
             "Eq (27) without S_safe", "gap.merge / gap.continuous"),
    _nocheck("ramp.drop_min_amax", _e(C, "ramp_adjust", "keep0", k=1), (0,),
             "a' not capped by R's maximum acceleration", "actuation"),
    _nocheck("ramp.halve_decel_pp1", _e(C, "ramp_adjust", "sub", old="-d", new="-x.half(d)"), (1,),
             "p+1 brakes at half Eq (30)", "gap.merge / gap.continuous"),
    _nocheck("ramp.length_p_as_R", _e(C, "ramp_adjust", "sub", old="x.length(p)", new="x.length(R)"), (3,),
             "Eq (27) with L_R = L_CAV for L_p = L_CAT", "gap.merge / gap.continuous"),
    _nocheck("ramp.drop_ref5_max", _e(C, "ramp_adjust", "keep0", k=2), (1,),
             "Ref-5 dropped: p+1 may end faster than R", "gap.continuous"),
    _nocheck("lc.shift_t_lc",
             _e(C, "lane_change", "sub", old="planned(p, 'outer', x.const(p), t_lc, 'inner')",
                new="planned(p, 'outer', x.const(p), t_lc + x.c(1), 'inner')"), (10,),
             "p changes lanes 1 s late", "gap.lane_change / gap.continuous"),
    _nocheck("lc.drop_S_in_4", _e(C, "lane_change", "sub", old="S", new="x.c(0)", k=2), (10,),
             "Eq (4) without S_safe", "gap.lane_change"),
    _nocheck("lc.halve_decel_qp1", _e(C, "lane_change", "sub", old="-d", new="-x.half(d)"), (10,),
             "q+1 brakes at half Eq (4)", "gap.lane_change / gap.continuous"),
    _nocheck("lc.drop_ref2_max", _e(C, "lane_change", "keep0", k=0), (10,),
             "Ref-2 dropped: q+1 may end faster than p", "gap.continuous"),
)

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
    """Prove ``reference`` with the mutant applied on its shapes (in this process)."""
    from .domain import shapes
    from .prove import prove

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
