"""The admissible states every proof is about — stated once, printed in every report."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import z3
from mergeproof.strategies.arith import Num
from mergeproof.strategies.controllers import Controller, as_controller
from mergeproof.strategies.domain import Domain, conditions
from mergeproof.strategies.params import DEFAULT, Params
from mergeproof.strategies.state import Neighbourhood, Vehicle

from .symbolic import SymArith
from .terms import real


@dataclass(frozen=True)
class Shape:
    """Which vehicles exist around p, and their types (structure, not numbers).

    ``p`` None: a gap of ``gap.accept`` (``strategies.state.gap``), ``pm1`` its leader and
    ``pp1`` its follower (each present or absent), no inner-lane vehicle."""

    R: str
    p: str | None
    pm1: str | None
    pp1: str | None
    q: bool
    qp1: bool
    match: bool = False  # a gap taken at R's target speed (``strategies.state.gap``)

    @property
    def key(self) -> str:
        if self.p is None:
            at = " at v*" if self.match else ""
            return f"R={self.R} gap{at}: lead={self.pm1 or '-'} follow={self.pp1 or '-'}"
        return (f"R={self.R} p={self.p} p-1={self.pm1 or '-'} p+1={self.pp1 or '-'} "
                f"q={'CAV' if self.q else '-'} q+1={'CAV' if self.qp1 else '-'}")


def shapes() -> list[Shape]:
    """Every structurally different neighbourhood the case logic distinguishes.

    Indices are stable (reports, mutants and ``--shapes`` name shapes by index): the
    ramp-adjust shapes with a p−1 come after the 45 of earlier versions, the gaps of
    ``gap.accept`` (``reference`` only: ``for_controller``) last, those taken at R's
    target speed (``match``) after them.
    """
    out = []
    opt = (None, "CAV", "CAT")
    for p in ("CAV", "CAT"):
        for pp1 in opt:  # R a CAV: p−1, p and p+1 enter ramp_adjust
            out.append(Shape("CAV", p, None, pp1, False, False))
    for pp1 in opt:
        out.append(Shape("CAT", "CAT", None, pp1, False, False))
    for pm1 in opt:
        for pp1 in opt:
            for q in (False, True):
                for qp1 in (False, True):
                    out.append(Shape("CAT", "CAV", pm1, pp1, q, qp1))
    for R, p in (("CAV", "CAV"), ("CAV", "CAT"), ("CAT", "CAT")):
        for pm1 in opt[1:]:
            for pp1 in opt:
                out.append(Shape(R, p, pm1, pp1, False, False))
    for R in ("CAV", "CAT"):
        for lead in opt:
            for follow in opt:
                out.append(Shape(R, None, lead, follow, False, False))
    for R in ("CAV", "CAT"):
        for lead in opt:
            for follow in opt:
                out.append(Shape(R, None, lead, follow, False, False, True))
    return out


def for_controller(controller: str | Controller, todo: list[Shape] | None = None) -> list[Shape]:
    """The shapes (of ``todo``, default all) a controller's decision can meet: those with
    a cooperative vehicle p if it ``cooperates``, the gaps if it takes ``gaps`` (``paper``
    has no ``gap.accept``)."""
    ctl = as_controller(controller)
    todo = shapes() if todo is None else todo
    return [s for s in todo if (ctl.cooperates if s.p is not None else ctl.gaps)]


def neighbourhood(shape: Shape, x: Callable[[str], Num], v: Callable[[str], Num]) -> Neighbourhood:
    """The shape's vehicles in their roles (absent ones None), state by name: ``x(name)``,
    ``v(name)`` — z3 variables for the proofs, exact values for a re-check."""
    def veh(name: str, vtype: str | None, lane: str) -> Vehicle | None:
        return Vehicle(name, vtype, lane, x(name), v(name)) if vtype else None

    return Neighbourhood(veh("R", shape.R, "ramp"), veh("p", shape.p, "outer"),  # type: ignore[arg-type]
                         veh("pm1", shape.pm1, "outer"), veh("pp1", shape.pp1, "outer"),
                         veh("q", "CAV" if shape.q else None, "inner"),
                         veh("qp1", "CAV" if shape.qp1 else None, "inner"), shape.match)


def symbolic_state(shape: Shape, dom: Domain, P: Params = DEFAULT) -> tuple[Neighbourhood, list[z3.BoolRef]]:
    """z3 variables (``terms.Term``: build on them with ``SymArith(..., fast=True)``) for the
    shape's vehicles and the domain constraints on them."""
    nb = neighbourhood(shape, lambda n: real(f"{n}.x"), lambda n: real(f"{n}.v"))
    return nb, conditions(SymArith([], fast=True), nb, dom, P)
