"""AST mutation of the project's own source, applied in this process (``verify.mutants``).

An ``Edit`` is an operator applied to the k-th matching site of one function (or one
dataclass) of any module of ``strategies`` or ``verify``.  ``applied(m)`` parses the
module's source, mutates the syntax tree, compiles the whole mutated module into a
fresh ``types.ModuleType`` and, for the duration of the ``with`` block, gives the
*original* function object the mutated code object (``__code__``) — or, for a
dataclass, the mutated field defaults.  Every reference to that function (imported by
name anywhere, bound as a method) then runs the mutant; the original is restored on exit.

Each mutated site is wrapped in ``__mutant_hit__(…)`` (a counter put in the module's
globals while the mutant is applied), so a surviving mutant can be told apart from a
mutant whose code is never reached.
"""

from __future__ import annotations

import ast
import dataclasses
import importlib
import inspect
import types
from collections import Counter
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field

HIT = "__mutant_hit__"


@dataclass(frozen=True)
class Edit:
    """``op`` at the ``k``-th site of ``module.function`` (``Class.method`` for methods,
    ``Class`` for a dataclass's field defaults).

    ops: ``flip`` (``.lt`` <-> ``.le``), ``swap`` (swap the two arguments of ``.lt``/``.le``),
    ``keep0``/``keep1`` (``.max``/``.min`` call -> its first / second argument),
    ``drop`` (the statement whose source starts with ``old`` -> nothing),
    ``sub`` (the expression whose source is exactly ``old`` -> ``new``),
    ``first`` (the statement ``new`` put before the function's first statement),
    ``default`` (the default of the dataclass field named ``old`` -> ``new``).
    """

    module: str
    function: str
    op: str
    k: int = 0
    old: str = ""
    new: str = ""


def hit(node: ast.expr) -> ast.expr:
    """``node`` wrapped in the hit counter: the mutant's code ran when it is evaluated."""
    return ast.Call(ast.Name(HIT, ast.Load()), [node], [])


class Mutator(ast.NodeTransformer):
    """Post-order walk: sites are counted in source order of their last token."""

    def __init__(self, e: Edit) -> None:
        self.e = e
        self.seen = 0
        self.done = False

    def mine(self) -> bool:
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
            if ast.unparse(node) == self.e.old and self.mine():
                self.done = True
                return hit(ast.parse(self.e.new, mode="eval").body)
            return node
        if not (isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) and len(node.args) == 2):
            return node
        f = node.func
        if op in ("flip", "swap") and f.attr in ("lt", "le") and self.mine():
            self.done = True
            if op == "flip":
                f.attr = "le" if f.attr == "lt" else "lt"
            else:
                node.args = node.args[::-1]
            return hit(node)
        if op in ("keep0", "keep1") and f.attr in ("max", "min") and self.mine():
            self.done = True
            return hit(node.args[0 if op == "keep0" else 1])
        return node


def drop(fn: ast.FunctionDef, e: Edit) -> tuple[bool, int]:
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
                        stmts[i] = ast.Expr(hit(ast.Constant(None)))
                        return True, seen + 1
                    seen += 1
    return False, seen


def default(cls: ast.ClassDef, e: Edit) -> tuple[bool, int]:
    """The default of field ``e.old`` of a dataclass -> ``e.new``."""
    for st in cls.body:
        if isinstance(st, ast.AnnAssign) and isinstance(st.target, ast.Name) and st.target.id == e.old:
            st.value = hit(ast.parse(e.new, mode="eval").body)
            return True, 1
    return False, 0


def find(tree: ast.Module, qualname: str) -> ast.FunctionDef | ast.ClassDef:
    """The syntax tree of ``qualname`` (a function, ``Class.method`` or a class)."""
    body: list[ast.stmt] = tree.body
    parts = qualname.split(".")
    for i, part in enumerate(parts):
        for node in body:
            last = i == len(parts) - 1
            if last and isinstance(node, (ast.FunctionDef, ast.ClassDef)) and node.name == part:
                return node
            if not last and isinstance(node, ast.ClassDef) and node.name == part:
                body = node.body
                break
        else:
            break
    raise LookupError(f"no function {qualname}")


def resolve(ns: object, qualname: str) -> types.FunctionType | type:
    """The live object of ``qualname`` in module ``ns``: the plain function under a
    property, staticmethod, classmethod or ``functools.wraps`` decorator (such as
    ``strategies.arith.memoised``), whose ``__code__`` can be swapped."""
    obj = ns
    for part in qualname.split("."):
        obj = inspect.getattr_static(obj, part) if isinstance(obj, type) else getattr(obj, part)
    if isinstance(obj, property):
        obj = obj.fget
    if isinstance(obj, (staticmethod, classmethod)):
        obj = obj.__func__
    return inspect.unwrap(obj) if callable(obj) and not isinstance(obj, type) else obj  # type: ignore[return-value]


def mutated_source(module: str, edits: tuple[Edit, ...]) -> str:
    """The mutated module's source (for reading a mutant; ``applied`` compiles the tree)."""
    return ast.unparse(mutated_tree(module, edits))


def mutated_tree(module: str, edits: tuple[Edit, ...]) -> ast.Module:
    """The module's syntax tree with ``edits`` applied; a site that is not there raises."""
    mod = importlib.import_module(module)
    tree = ast.parse(inspect.getsource(mod))
    for e in edits:
        fn = find(tree, e.function)
        if e.op == "drop":
            done, seen = drop(fn, e)  # type: ignore[arg-type]
        elif e.op == "default":
            done, seen = default(fn, e)  # type: ignore[arg-type]
        elif e.op == "first":
            fn.body.insert(0, ast.parse(e.new).body[0])
            fn.body.insert(0, ast.Expr(hit(ast.Constant(None))))
            done, seen = True, 1
        else:
            m = Mutator(e)
            m.visit(fn)
            done, seen = m.done, m.seen
        if not done:
            raise LookupError(f"{e}: only {seen} matching sites")
    return ast.fix_missing_locations(tree)


@dataclass
class Hits:
    """How often the mutated sites were evaluated while the mutant was applied."""

    count: Counter = field(default_factory=Counter)

    def __call__(self, v: object) -> object:
        self.count["hit"] += 1
        return v


def swap_defaults(old: type, new: type, undo: list) -> None:
    """Give dataclass ``old`` the field defaults of ``new`` (its mutated twin)."""
    init = old.__init__  # type: ignore[misc]
    undo.append((init, "__defaults__", init.__defaults__))
    init.__defaults__ = new.__init__.__defaults__  # type: ignore[misc]
    for f in dataclasses.fields(old):
        if f.default is not dataclasses.MISSING:
            undo.append((old, f.name, getattr(old, f.name)))
            setattr(old, f.name, getattr(new, f.name))


@contextmanager
def applied(name: str, edits: tuple[Edit, ...]) -> Iterator[Hits]:
    """Run the mutated code inside the block (in this process); restore afterwards."""
    hits = Hits()
    undo: list[tuple[object, str, object]] = []
    mods: list[types.ModuleType] = []
    try:
        for module in dict.fromkeys(e.module for e in edits):
            mine = tuple(e for e in edits if e.module == module)
            orig = importlib.import_module(module)
            fresh = types.ModuleType(module)
            # The counter is needed while the fresh module runs too: a mutated default is
            # evaluated when its class is made.
            fresh.__dict__.update(__package__=orig.__package__, __file__=orig.__file__, __name__=module,
                                  **{HIT: hits})
            exec(compile(mutated_tree(module, mine), f"<mutant {name}: {module}>", "exec"), fresh.__dict__)
            orig.__dict__[HIT] = hits
            mods.append(orig)
            for fname in dict.fromkeys(e.function for e in mine):
                old, new = resolve(orig, fname), resolve(fresh, fname)
                if isinstance(old, type):
                    swap_defaults(old, new, undo)  # type: ignore[arg-type]
                    continue
                if old.__code__.co_freevars != new.__code__.co_freevars:  # type: ignore[union-attr]
                    raise RuntimeError(f"{fname}: closure changed")
                undo.append((old, "__code__", old.__code__))
                old.__code__ = new.__code__  # type: ignore[union-attr]
        yield hits
    finally:
        for obj, attr, value in reversed(undo):
            setattr(obj, attr, value)
        for mod in mods:
            mod.__dict__.pop(HIT, None)
