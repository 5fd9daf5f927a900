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


def arithmetic(mk: Callable[..., Any], name: str, reflected: bool = False) -> Callable[[Term, Any], Any]:
    """``Term.<name>``: ``mk`` of the two sides (the other one first if ``reflected``)."""
    def op(self: Term, o: Any) -> Any:
        b = self.other(o)
        if b is None:
            return getattr(z3.ArithRef, name)(self, o)
        arr = (z3.Ast * 2)(*((b, self.ast) if reflected else (self.ast, b)))
        return Term(mk(self.ctx.ref(), 2, arr), self.ctx)
    return op


def relation(mk: Callable[..., Any], name: str) -> Callable[[Term, Any], Any]:
    """``Term.<name>``: the comparison ``mk`` of self and the other side."""
    def op(self: Term, o: Any) -> Any:
        b = self.other(o)
        if b is None:
            return getattr(z3.ArithRef, name)(self, o)
        return z3.BoolRef(mk(self.ctx.ref(), self.ast, b), self.ctx)
    return op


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

    __add__ = arithmetic(z3.Z3_mk_add, "__add__")
    __radd__ = arithmetic(z3.Z3_mk_add, "__radd__", reflected=True)
    __sub__ = arithmetic(z3.Z3_mk_sub, "__sub__")
    __rsub__ = arithmetic(z3.Z3_mk_sub, "__rsub__", reflected=True)
    __mul__ = arithmetic(z3.Z3_mk_mul, "__mul__")
    __rmul__ = arithmetic(z3.Z3_mk_mul, "__rmul__", reflected=True)
    __le__ = relation(z3.Z3_mk_le, "__le__")
    __lt__ = relation(z3.Z3_mk_lt, "__lt__")
    __ge__ = relation(z3.Z3_mk_ge, "__ge__")
    __gt__ = relation(z3.Z3_mk_gt, "__gt__")

    def __neg__(self) -> Term:
        return Term(z3.Z3_mk_unary_minus(self.ctx.ref(), self.ast), self.ctx)

    # A class that defines comparisons must name these again to keep z3's.
    __eq__ = z3.ArithRef.__eq__
    __ne__ = z3.ArithRef.__ne__
    __hash__ = z3.ArithRef.__hash__


def wrap(e: z3.ArithRef) -> Term:
    """``e`` as a ``Term`` (the same term); ``e`` must be real-sorted."""
    return Term(e.as_ast(), e.ctx)


def real(name: str) -> Term:
    """The real constant ``name``."""
    return wrap(z3.Real(name))
