"""Symbolic execution of the controller's own code over z3 terms (trusted core).

``SymArith`` implements ``strategies.arith.Arith`` with z3 reals.  Every
``decide(b)`` is a branch point: the run follows an explicit choice sequence and
records ``b`` or ``¬b`` in the path condition (as CrossHair does); ``explore``
enumerates all feasible choice sequences depth first.  Division, square root and
interval choice introduce fresh variables with defining axioms and record a
``defined`` side condition under the path condition of the moment.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from fractions import Fraction
from typing import Any

import z3
from mergeproof.strategies.kinematics import Piece, Trajectory

from .terms import real, wrap

#: Satisfiability of ``cond`` under fresh-variable axioms and the path's guards:
#: "sat" | "unsat" | "unknown".  Only "unsat" prunes a branch side.
Oracle = Callable[[z3.BoolRef, list[z3.BoolRef], list[z3.BoolRef]], str]


@dataclass(frozen=True)
class SideCondition:
    """Obligation ``defined``: under ``pc`` (path condition then), ``cond`` must hold."""

    what: str
    eq: str
    pc: tuple[z3.BoolRef, ...]
    cond: z3.BoolRef


@dataclass(frozen=True)
class Exit:
    """A check of ``reference`` on the way: where ``cond`` fails (under ``pc``), the
    decision is ``fallback``."""

    label: str
    pc: tuple[z3.BoolRef, ...]
    axioms: tuple[z3.BoolRef, ...]
    cond: z3.BoolRef


class SymArith:
    """z3-term arithmetic that records guards, axioms and side conditions."""

    concrete = False

    def __init__(self, choices: list[bool], oracle: Oracle | None = None, tag: str = "",
                 exits: bool = True, memo: dict | None = None, fast: bool = False) -> None:
        self.choices = list(choices)
        # ``fast``: numerals, fresh variables and If-terms as ``terms.Term``, for states whose
        # variables are Terms (``domain.symbolic_state``).  Not mixed with plain z3 terms:
        # Python asks a subclass's reflected comparison first, so ``plain < Term`` would be
        # built as ``Term > plain`` — the same relation, another term, and the lemmas that
        # match terms syntactically (``pair``, ``shield``) build theirs from plain ones.
        self.fast = fast
        self.pos = 0
        self.guards: list[z3.BoolRef] = []
        self.labels: list[str] = []
        self.axioms: list[z3.BoolRef] = []
        self.side: list[SideCondition] = []
        self.forced: list[bool] = []  # per decision: is the other side not to be explored?
        self.exits: list[Exit] = []
        self.oracle = oracle
        self.tag = tag  # keeps fresh names of separate explorations apart
        # ``ref.`` labels are exits only for a controller that declares them so
        # (``strategies.interface.Controller.exits``): else every side is explored.
        self.ref_exits = exits
        self._n = 0
        # ``cached``: the same terms are built again and again (a trajectory's pieces, its
        # position at the obligation's t, the plan check's quadratics); z3 would hash-cons
        # them, but building costs.  ``memo`` may be shared by the arithmetics of one shape:
        # exploration re-runs the controller from the start for every path, and the
        # obligations ask for the plan check's own terms again (measured on shape 40: 972
        # builds of ``room_ge`` in exploration, 339 of them different).
        self.memo: dict[tuple, tuple[tuple, Any]] = {} if memo is None else memo

    def cached(self, key: tuple, build: Callable[[], Any]) -> Any:
        """``build()`` once per key.  z3 terms in the key count by their id, trajectories
        and pieces by their terms (equal ones are built by every run), other objects by
        identity; the memo keeps them alive, so no id is reused.  Only for branch-free
        builds that make no fresh variable: a cached ``decide`` would not be recorded again,
        a cached fresh variable would lose its axioms — refused."""
        k = tuple(term_key(x) for x in key)
        hit = self.memo.get(k)
        if hit is None:
            marks = (self.pos, self._n, len(self.axioms), len(self.side))
            value = build()
            if marks != (self.pos, self._n, len(self.axioms), len(self.side)):
                raise RuntimeError(f"cached build of {key[0]!r} branched or made a fresh variable")
            hit = self.memo[k] = (key, value)
        return hit[1]

    # numbers ----------------------------------------------------------------------
    def num(self, x: int | Fraction | str) -> z3.ArithRef:
        f = Fraction(x)
        # The controller names the same constants on every run (measured: 47 thousand
        # numerals for four shapes): one term per value, in the memo like any build.
        k = ("num", f, self.fast)  # a shared memo must not hand a plain term to a fast arithmetic
        hit = self.memo.get(k)
        if hit is None:
            v = z3.RealVal(f"{f.numerator}/{f.denominator}")
            hit = self.memo[k] = (k, wrap(v) if self.fast else v)
        return hit[1]

    def fresh(self, name: str) -> z3.ArithRef:
        self._n += 1
        name = f"{self.tag}{name}!{self._n}"
        return real(name) if self.fast else z3.Real(name)

    def _const(self, e: Any) -> Fraction | None:
        e = z3.simplify(e) if z3.is_expr(e) else e
        if z3.is_rational_value(e):
            return Fraction(e.numerator_as_long(), e.denominator_as_long())
        return None

    def div(self, a: Any, b: Any, eq: str) -> Any:
        cb = self._const(b)
        if cb is not None:
            if cb == 0:
                self.side.append(SideCondition("division by zero", eq, tuple(self.guards), z3.BoolVal(False)))
                return self.fresh("div0")
            return a * self.num(1 / cb)
        q = self.fresh("q")
        self.axioms.append(z3.Implies(b != 0, q * b == a))
        self.side.append(SideCondition("division by zero", eq, tuple(self.guards), b != 0))
        return q

    def sqrt(self, a: Any, eq: str) -> Any:
        y = self.fresh("sqrt")
        self.axioms.append(y >= 0)
        self.axioms.append(z3.Implies(a >= 0, y * y == a))
        self.side.append(SideCondition("square root of a negative", eq, tuple(self.guards), a >= 0))
        return y

    def pick(self, lo: Any, hi: Any, choice: Any, eq: str) -> Any:
        self.side.append(SideCondition("empty interval", eq, tuple(self.guards), lo <= hi))
        return choice

    # booleans ---------------------------------------------------------------------
    def lt(self, a: Any, b: Any) -> z3.BoolRef:
        return a < b

    def le(self, a: Any, b: Any) -> z3.BoolRef:
        return a <= b

    def ge(self, a: Any, b: Any) -> z3.BoolRef:
        return a >= b

    def gt(self, a: Any, b: Any) -> z3.BoolRef:
        return a > b

    def and_(self, *bs: Any) -> Any:
        return connective(z3.Z3_mk_and, bs) if bs else z3.BoolVal(True)

    def all_of(self, bs: Any) -> Any:
        return self.and_(*bs)

    def any_of(self, bs: Any) -> Any:
        return self.or_(*bs)

    def or_(self, *bs: Any) -> Any:
        return connective(z3.Z3_mk_or, bs) if bs else z3.BoolVal(False)

    def not_(self, b: Any) -> Any:
        return z3.Not(z3.BoolVal(b) if isinstance(b, bool) else b)

    def implies(self, a: Any, b: Any) -> Any:
        return z3.Implies(a, b)

    def ite(self, b: Any, x: Any, y: Any) -> Any:
        return self.numeric(z3.If(b, x, y))

    def min(self, a: Any, b: Any) -> Any:
        return self.numeric(z3.If(a <= b, a, b))

    def max(self, a: Any, b: Any) -> Any:
        return self.numeric(z3.If(b <= a, a, b))

    def numeric(self, e: Any) -> Any:
        """With ``fast``, a real term as a ``terms.Term``; else ``e``."""
        return wrap(e) if self.fast and isinstance(e, z3.ArithRef) and e.is_real() else e

    def decide(self, b: Any, label: str) -> bool:
        b = z3.BoolVal(b) if isinstance(b, bool) else b
        sb = z3.simplify(b)
        if z3.is_true(sb) or z3.is_false(sb):
            return z3.is_true(sb)
        if self.pos < len(self.choices):
            c = self.choices[self.pos]
            forced = False
        elif self.ref_exits and label.startswith("ref."):
            # reference's own checks: the failing side raises ``Infeasible`` at once and
            # ends in ``fallback``, whose plan does not depend on how it got there.  It
            # is not explored here: ``exits`` records it, and the fallback plan is
            # explored once, over the whole domain (``verify.core.engine.explore_shape``).
            c, forced = True, True
            self.choices.append(c)
            self.exits.append(Exit(label, tuple(self.guards), tuple(self.axioms), b))
        else:
            c, forced = self._first_feasible(b)
            self.choices.append(c)
        self.pos += 1
        self.forced.append(forced)
        self.guards.append(b if c else z3.Not(b))
        self.labels.append(label if c else f"not {label}")
        return c

    def _first_feasible(self, b: z3.BoolRef) -> tuple[bool, bool]:
        """Take the True side unless it is infeasible; report whether the choice was forced."""
        if self.oracle is None:
            return True, False
        if self.oracle(b, self.axioms, self.guards) == "unsat":
            return False, True
        if self.oracle(z3.Not(b), self.axioms, self.guards) == "unsat":
            return True, True
        return True, False


def connective(mk: Callable[..., Any], bs: tuple[Any, ...]) -> z3.BoolRef:
    """``z3.And``/``z3.Or`` of Booleans (Python bools taken as z3's) through z3's C API:
    z3's own wrapper re-checks and merges the sorts of every argument, a fifth of a
    shape's exploration here.  A non-Boolean argument is refused by z3 itself."""
    args = [z3.BoolVal(b) if isinstance(b, bool) else b for b in bs]
    ctx = args[0].ctx
    arr = (z3.Ast * len(args))(*[a.as_ast() for a in args])
    return z3.BoolRef(mk(ctx.ref(), len(args), arr), ctx)


def term_key(x: Any) -> Any:
    """A memo key's part: z3 terms by id, trajectories and pieces by their terms, plain
    values by value, anything else by identity."""
    if isinstance(x, z3.AstRef):
        return x.get_id()
    if x is None or isinstance(x, (str, int, bool)):
        return x
    if isinstance(x, Piece):
        return ("piece", *(term_key(v) for v in (x.t0, x.t1, x.x, x.v, x.a)))
    if isinstance(x, Trajectory):
        return ("traj", term_key(x.x0), term_key(x.v0), *(term_key(v) for seg in x.segments for v in seg))
    return ("id", id(x))


@dataclass
class PathResult:
    """One explored path: its choices, guards, axioms, side conditions and the outcome."""

    choices: list[bool]
    guards: list[z3.BoolRef]
    labels: list[str]
    axioms: list[z3.BoolRef]
    side: list[SideCondition]
    value: Any
    error: BaseException | None = None
    extra: dict = field(default_factory=dict)
    exits: list[Exit] = field(default_factory=list)

    @property
    def pc(self) -> list[z3.BoolRef]:
        return self.guards


def explore(run: Callable[[SymArith], Any], oracle: Oracle | None = None,
            max_paths: int = 10_000, tag: str = "", exits: bool = True, memo: dict | None = None,
            fast: bool = False) -> list[PathResult]:
    """All paths of ``run`` (depth first over choice sequences).

    With an ``oracle`` a branch side that is unsatisfiable under the path condition is
    never entered, so every returned path is feasible unless the oracle said unknown.
    ``memo``: shared by the runs (``SymArith.cached``).
    """
    out: list[PathResult] = []
    stack: list[list[bool]] = [[]]
    while stack:
        if len(out) >= max_paths:
            raise RuntimeError(f"more than {max_paths} paths")
        prefix = stack.pop()
        ar = SymArith(prefix, oracle, tag, exits, memo, fast)
        err: BaseException | None = None
        value = None
        try:
            value = run(ar)
        except Exception as e:  # noqa: BLE001 - an exception ends the path; it is reported
            err = e
        out.append(PathResult(ar.choices, ar.guards, ar.labels, ar.axioms, ar.side, value, err,
                              exits=ar.exits))
        for i in range(len(prefix), len(ar.choices)):
            if not ar.forced[i]:
                stack.append(ar.choices[:i] + [not ar.choices[i]])
    return out
