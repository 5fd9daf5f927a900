"""Real z3 terms whose arithmetic is built through z3's C API.

The controller's formulas are written with Python operators (``strategies.arith``);
over z3 terms each ``+`` or ``<=`` goes through z3's wrapper, which re-checks and
merges the sorts of both sides every time — about two thirds of an operation's cost
(measured: 7.3 against 2.7 µs), and a shape's exploration makes some 45 thousand.  A
``Term`` builds the very same application (``Z3_mk_add`` of the two, as z3's own
``__add__`` does, so the same hash-consed term) when the other side is a real term or a
Python int; anything else is left to z3's operator.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import z3


class Term(z3.ArithRef):
    """A real-sorted z3 term (``wrap`` makes one) with fast + − × and comparisons."""

    def other(self, o: Any) -> Any:
        """The C-API argument for ``o``, or None where z3's own operator must decide."""
        if type(o) is Term:
            return o.ast
        if type(o) is int:
            return z3.RealVal(o, self.ctx).ast
        if isinstance(o, z3.ArithRef) and o.ctx is self.ctx and o.is_real():
            return o.ast
        return None

    def app(self, mk: Callable[..., Any], a: Any, b: Any) -> Term:
        arr = (z3.Ast * 2)(a, b)
        return Term(mk(self.ctx.ref(), 2, arr), self.ctx)

    def __add__(self, o: Any) -> Any:
        b = self.other(o)
        return super().__add__(o) if b is None else self.app(z3.Z3_mk_add, self.ast, b)

    def __radd__(self, o: Any) -> Any:
        b = self.other(o)
        return super().__radd__(o) if b is None else self.app(z3.Z3_mk_add, b, self.ast)

    def __sub__(self, o: Any) -> Any:
        b = self.other(o)
        return super().__sub__(o) if b is None else self.app(z3.Z3_mk_sub, self.ast, b)

    def __rsub__(self, o: Any) -> Any:
        b = self.other(o)
        return super().__rsub__(o) if b is None else self.app(z3.Z3_mk_sub, b, self.ast)

    def __mul__(self, o: Any) -> Any:
        b = self.other(o)
        return super().__mul__(o) if b is None else self.app(z3.Z3_mk_mul, self.ast, b)

    def __rmul__(self, o: Any) -> Any:
        b = self.other(o)
        return super().__rmul__(o) if b is None else self.app(z3.Z3_mk_mul, b, self.ast)

    def __neg__(self) -> Term:
        return Term(z3.Z3_mk_unary_minus(self.ctx.ref(), self.ast), self.ctx)

    def compare(self, mk: Callable[..., Any], o: Any, fallback: Callable[[Any], Any]) -> Any:
        b = self.other(o)
        return fallback(o) if b is None else z3.BoolRef(mk(self.ctx.ref(), self.ast, b), self.ctx)

    def __le__(self, o: Any) -> Any:
        return self.compare(z3.Z3_mk_le, o, super().__le__)

    def __lt__(self, o: Any) -> Any:
        return self.compare(z3.Z3_mk_lt, o, super().__lt__)

    def __ge__(self, o: Any) -> Any:
        return self.compare(z3.Z3_mk_ge, o, super().__ge__)

    def __gt__(self, o: Any) -> Any:
        return self.compare(z3.Z3_mk_gt, o, super().__gt__)

    # z3's ArithRef defines these; a subclass that overrides comparisons must keep them.
    __eq__ = z3.ArithRef.__eq__
    __ne__ = z3.ArithRef.__ne__
    __hash__ = z3.ArithRef.__hash__


def wrap(e: z3.ArithRef) -> Term:
    """``e`` as a ``Term`` (the same term); ``e`` must be real-sorted."""
    return Term(e.as_ast(), e.ctx)


def real(name: str) -> Term:
    """The real constant ``name``."""
    return wrap(z3.Real(name))
