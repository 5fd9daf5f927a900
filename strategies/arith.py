"""The arithmetic interface the controller's formulas are written against (trusted core).

Every equation of the paper is written once, in ``strategies/cases.py``, against an
``Arith``. The same code then runs

* over floats (``FloatArith``) inside the SUMO replay and the experiments,
* over exact rationals with rigorous square-root enclosures (``ExactArith``) for the
  exact re-check of counterexamples and for exact kinematics tests,
* over z3 terms (``verify.core.symbolic.SymArith``), where each ``decide`` is a branch
  point explored on both sides and each ``div``/``sqrt``/``pick`` records a
  ``defined`` side condition.

Rules for code written against an ``Arith``:

* numbers are combined with ``+ - *`` and unary ``-`` only; constants enter through
  ``ar.num``; division and square root go through ``ar.div`` / ``ar.sqrt``;
* comparisons (``ar.lt`` …) return the arithmetic's *boolean* (a Python bool or a
  z3 BoolRef), combined with ``ar.and_`` / ``ar.or_`` / ``ar.not_``;
* Python control flow may only branch on ``ar.decide(b, label)``;
* ``ar.cached(key, build)`` may hand back an earlier ``build()`` of the same key (the z3
  arithmetic memoises; the concrete ones build): only for branch-free builds
  (``memoised`` wraps such a function).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass
from fractions import Fraction
from functools import wraps
from inspect import signature
from math import isqrt
from typing import Any, Protocol, TypeVar

Num = Any  # float | Interval | z3.ArithRef — kept opaque on purpose
Bool = Any  # bool | z3.BoolRef
T = TypeVar("T")


def memoised(f: Callable[..., T]) -> Callable[..., T]:
    """A branch-free builder ``f(ar, ...)`` whose terms the z3 arithmetic builds once per
    arguments (``Arith.cached``; defaults filled in, so that a call that spells one out
    meets one that does not); over numbers it is simply called."""
    sig = signature(f)
    params = list(sig.parameters.values())[1:]
    defaults = tuple(p.default for p in params)
    # Positional calls (nearly all) take their key without ``inspect``: the key is the
    # same as ``bind`` + ``apply_defaults`` would give.
    plain = all(p.kind is p.POSITIONAL_OR_KEYWORD for p in params)
    needed = sum(p.default is p.empty for p in params)

    @wraps(f)
    def build(ar: Any, *args: Any, **kw: Any) -> T:
        if ar.concrete:
            return f(ar, *args, **kw)
        if plain and not kw and needed <= len(args) <= len(params):
            key = (f.__qualname__, *args, *defaults[len(args):])
        else:
            bound = sig.bind(ar, *args, **kw)
            bound.apply_defaults()
            key = (f.__qualname__, *list(bound.arguments.values())[1:])
        return ar.cached(key, lambda: f(ar, *args, **kw))
    return build


class Undefined(ArithmeticError):
    """A formula is undefined at this state: division by zero, sqrt of a negative,
    or a value chosen from an empty interval (obligation ``defined``)."""

    def __init__(self, what: str, eq: str) -> None:
        super().__init__(f"{what} in Eq {eq}")
        self.what = what
        self.eq = eq


class Undecided(ArithmeticError):
    """Exact evaluation could not decide a comparison (two enclosures overlap)."""


class Arith(Protocol):
    concrete: bool  # numbers, not terms: a result may be kept on the objects it is about

    def num(self, x: int | Fraction | str) -> Num: ...
    def div(self, a: Num, b: Num, eq: str) -> Num: ...
    def sqrt(self, a: Num, eq: str) -> Num: ...
    def pick(self, lo: Num, hi: Num, choice: Num, eq: str) -> Num: ...
    def lt(self, a: Num, b: Num) -> Bool: ...
    def le(self, a: Num, b: Num) -> Bool: ...
    def and_(self, *bs: Bool) -> Bool: ...
    def or_(self, *bs: Bool) -> Bool: ...
    def not_(self, b: Bool) -> Bool: ...
    def ite(self, b: Bool, x: Num, y: Num) -> Num: ...
    def all_of(self, bs: Iterable[Bool]) -> Bool: ...
    def any_of(self, bs: Iterable[Bool]) -> Bool: ...
    def decide(self, b: Bool, label: str) -> bool: ...
    def cached(self, key: tuple, build: Callable[[], T]) -> T: ...


class _Concrete:
    """Shared part of the concrete arithmetics: booleans are Python bools."""

    concrete = True

    def ge(self, a: Num, b: Num) -> bool:
        return self.le(b, a)  # type: ignore[attr-defined]

    def gt(self, a: Num, b: Num) -> bool:
        return self.lt(b, a)  # type: ignore[attr-defined]

    def and_(self, *bs: bool) -> bool:
        return all(bs)

    def or_(self, *bs: bool) -> bool:
        return any(bs)

    def all_of(self, bs: Iterable[bool]) -> bool:
        """``and_`` of a lazy sequence: a concrete arithmetic stops at the first False
        (the same verdict, without building the conditions after it)."""
        return all(bs)

    def any_of(self, bs: Iterable[bool]) -> bool:
        """``or_`` of a lazy sequence: stops at the first True."""
        return any(bs)

    def not_(self, b: bool) -> bool:
        return not b

    def implies(self, a: bool, b: bool) -> bool:
        return (not a) or b

    def ite(self, b: bool, x: Num, y: Num) -> Num:
        return x if b else y

    def min(self, a: Num, b: Num) -> Num:
        return self.ite(self.le(a, b), a, b)  # type: ignore[attr-defined]

    def max(self, a: Num, b: Num) -> Num:
        return self.ite(self.le(b, a), a, b)  # type: ignore[attr-defined]

    def decide(self, b: bool, label: str) -> bool:
        return bool(b)

    def cached(self, key: tuple, build: Callable[[], T]) -> T:
        return build()

    def pick(self, lo: Num, hi: Num, choice: Num, eq: str) -> Num:
        """Choose ``choice`` from [lo, hi]; an empty interval is ``Undefined``."""
        if not self.le(lo, hi):  # type: ignore[attr-defined]
            raise Undefined("empty interval", eq)
        return choice


class FloatArith(_Concrete):
    """Plain floats: what runs in SUMO."""

    #: ``num`` remembers at most this many constants before it starts afresh.
    MEMO = 4096

    def __init__(self) -> None:
        # id -> (the constant, its float): the controller asks for the same few Params
        # fractions millions of times per run, and float() of a Fraction costs ~0.4 µs.
        # Keeping the constant alive in the entry keeps its id from being reused.
        self.memo: dict[int, tuple[Any, float]] = {}

    def num(self, x: int | Fraction | str) -> float:
        hit = self.memo.get(id(x))
        if hit is not None and hit[0] is x:
            return hit[1]
        # float() of an int or Fraction rounds exactly like float(Fraction(x)).  ``type``,
        # not ``isinstance``: Fraction's ABC metaclass makes the latter slow.
        f = float(Fraction(x)) if type(x) is str else float(x)
        if len(self.memo) >= self.MEMO:
            self.memo.clear()
        self.memo[id(x)] = (x, f)
        return f

    def div(self, a: float, b: float, eq: str) -> float:
        if b == 0:
            raise Undefined("division by zero", eq)
        return a / b

    def sqrt(self, a: float, eq: str) -> float:
        if a < 0:
            raise Undefined("square root of a negative", eq)
        return float(a) ** 0.5

    def lt(self, a: float, b: float) -> bool:
        return a < b

    def le(self, a: float, b: float) -> bool:
        return a <= b


class Leaf(float):
    """A float that is exactly a known rational: an input or a constant of
    ``MarginArith`` (``exact``); arithmetic on it gives plain floats."""

    __slots__ = ("exact",)

    def __new__(cls, exact: Fraction) -> Leaf:
        self = super().__new__(cls, float(exact))
        self.exact = exact
        return self


class MarginArith(FloatArith):
    """Floats that decide a comparison only where rounding cannot.  Two ``Leaf``s (inputs
    and constants, ``num`` / ``leaf``) compare exactly.  Otherwise ``a <= b`` (and
    ``a < b``) is True when b − a > tol, False when a − b > tol, else ``Undecided``, with
    tol = 1e-6 + 1e-9 (|a| + |b|).  Sound for conditions built from their inputs by a few
    ``+ − ×`` whose intermediates stay below 1e5 in magnitude (the domain's: SI positions
    and speeds, squares of speeds, decel × distance): each is then within
    10 · 1e5 · 2^-52 < 3e-10 of its exact value, so a decided comparison is the exact
    one.  A caller falls back to ``ExactArith`` on ``Undecided`` (a computed value
    within a micrometre of a boundary): the same verdict at a fraction of the cost."""

    # The inputs the bound above is stated for: then positions × decel, gaps × 2 decel
    # (|gap| ≤ 1e4, decel ≤ 4.5) and squared speed differences all stay below 1e5.
    MAX_X, MAX_V = 5e3, 150.0

    def num(self, x: int | Fraction | str) -> Leaf:
        # Remembered as FloatArith remembers its floats (a Leaf is never changed): the
        # domain's conditions ask for the same Params fractions for every vehicle and pair.
        hit = self.memo.get(id(x))
        if hit is not None and hit[0] is x:
            return hit[1]
        leaf = Leaf(Fraction(x))
        if len(self.memo) >= self.MEMO:
            self.memo.clear()
        self.memo[id(x)] = (x, leaf)
        return leaf

    def leaf(self, x: float) -> Leaf:
        """An input float, exactly."""
        return Leaf(Fraction(x))

    def le(self, a: float, b: float) -> bool:
        if isinstance(a, Leaf) and isinstance(b, Leaf):
            return a.exact <= b.exact
        return self.margin(a, b)

    def lt(self, a: float, b: float) -> bool:
        if isinstance(a, Leaf) and isinstance(b, Leaf):
            return a.exact < b.exact
        return self.margin(a, b)  # outside the margin the strict and the weak one agree

    @staticmethod
    def margin(a: float, b: float) -> bool:
        d, tol = b - a, 1e-6 + 1e-9 * (abs(a) + abs(b))
        if d > tol:
            return True
        if d < -tol:
            return False
        raise Undecided("within the rounding margin")


@dataclass(frozen=True)
class Interval:
    """A closed interval [lo, hi] of rationals enclosing one exact real value.

    Without square roots every value is a point (lo == hi) and the arithmetic is
    plain ``Fraction`` arithmetic; a square root widens it to an enclosure of width
    below 2**-200, so comparisons stay decidable except at exact ties.
    """

    lo: Fraction
    hi: Fraction

    @staticmethod
    def of(x: Interval | int | Fraction) -> Interval:
        if isinstance(x, Interval):
            return x
        f = x if isinstance(x, Fraction) else Fraction(x)
        return Interval(f, f)

    def __add__(self, o: Interval | int | Fraction) -> Interval:
        o = Interval.of(o)
        if self.lo is self.hi and o.lo is o.hi:  # points (the common case): one sum
            r = self.lo + o.lo
            return Interval(r, r)
        return Interval(self.lo + o.lo, self.hi + o.hi)

    __radd__ = __add__

    def __neg__(self) -> Interval:
        if self.lo is self.hi:
            r = -self.lo
            return Interval(r, r)
        return Interval(-self.hi, -self.lo)

    def __sub__(self, o: Interval | int | Fraction) -> Interval:
        return self + (-Interval.of(o))

    def __rsub__(self, o: Interval | int | Fraction) -> Interval:
        return Interval.of(o) - self

    def __mul__(self, o: Interval | int | Fraction) -> Interval:
        o = Interval.of(o)
        if self.lo is self.hi and o.lo is o.hi:  # points: one product
            r = self.lo * o.lo
            return Interval(r, r)
        ps = (self.lo * o.lo, self.lo * o.hi, self.hi * o.lo, self.hi * o.hi)
        return Interval(min(ps), max(ps))

    __rmul__ = __mul__

    @property
    def point(self) -> bool:
        return self.lo == self.hi

    def mid(self) -> Fraction:
        return (self.lo + self.hi) / 2

    def __float__(self) -> float:
        return float(self.mid())


def _isqrt_fraction(x: Fraction, bits: int) -> tuple[Fraction, Fraction]:
    """Rational bounds lo <= sqrt(x) <= hi with hi - lo <= 2**-bits (x >= 0)."""
    if x == 0:
        return Fraction(0), Fraction(0)
    rn, rd = isqrt(x.numerator), isqrt(x.denominator)
    if rn * rn == x.numerator and rd * rd == x.denominator:  # a rational square: exact
        return Fraction(rn, rd), Fraction(rn, rd)
    scale = 1 << (2 * bits)
    n = x.numerator * scale // x.denominator  # floor(x * 4**bits)
    r = isqrt(n)
    lo = Fraction(r, 1 << bits)
    hi = Fraction(r + 1, 1 << bits)
    if lo * lo == x:
        return lo, lo
    # n <= x*4^bits < n+1, so r <= sqrt(x)*2^bits < r+1 up to the floor; widen hi once more.
    return lo, hi + Fraction(1, 1 << bits)


class ExactArith(_Concrete):
    """Exact rational arithmetic with rigorous enclosures for square roots.

    A comparison whose operands' enclosures overlap (and are not the same point)
    raises ``Undecided``: the exact re-check then reports ``unknown``, never a guess.
    """

    def __init__(self, bits: int = 200) -> None:
        self.bits = bits

    def num(self, x: int | Fraction | str) -> Interval:
        return Interval.of(Fraction(x))

    def div(self, a: Interval, b: Interval, eq: str) -> Interval:
        a, b = Interval.of(a), Interval.of(b)
        if b.lo <= 0 <= b.hi:
            if b.point:
                raise Undefined("division by zero", eq)
            raise Undecided(f"divisor enclosure contains 0 in Eq {eq}")
        if b.lo is b.hi:
            r = 1 / b.lo
            return a * Interval(r, r)
        inv = Interval(1 / b.hi, 1 / b.lo)
        return a * inv

    def sqrt(self, a: Interval, eq: str) -> Interval:
        a = Interval.of(a)
        if a.hi < 0:
            raise Undefined("square root of a negative", eq)
        if a.lo < 0:
            if a.point:
                raise Undefined("square root of a negative", eq)
            raise Undecided(f"sqrt argument enclosure straddles 0 in Eq {eq}")
        lo, _ = _isqrt_fraction(a.lo, self.bits)
        _, hi = _isqrt_fraction(a.hi, self.bits)
        return Interval(lo, lo) if lo == hi else Interval(lo, hi)

    def lt(self, a: Interval, b: Interval) -> bool:
        a, b = Interval.of(a), Interval.of(b)
        if a.hi < b.lo:
            return True
        if a.lo >= b.hi:
            return False
        raise Undecided("comparison of overlapping enclosures")

    def le(self, a: Interval, b: Interval) -> bool:
        a, b = Interval.of(a), Interval.of(b)
        if a.hi <= b.lo:
            return True
        if a.lo > b.hi:
            return False
        raise Undecided("comparison of overlapping enclosures")


def to_float(x: Num) -> float:
    """A concrete number (float, Fraction, Interval) as a float."""
    return float(x)


FLOAT = FloatArith()
MARGIN = MarginArith()
