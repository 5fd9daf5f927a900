"""The admissible states every proof is about — stated once, printed in every report."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict, dataclass
from fractions import Fraction as F

import z3

from strategies.arith import Arith, Bool, Num
from strategies.params import DEFAULT, Params
from strategies.safety import recoverable
from strategies.state import Neighbourhood, Vehicle

from .symbolic import SymArith


@dataclass(frozen=True)
class Shape:
    """Which vehicles exist around p, and their types (structure, not numbers)."""

    R: str
    p: str
    pm1: str | None
    pp1: str | None
    q: bool
    qp1: bool

    @property
    def key(self) -> str:
        return (f"R={self.R} p={self.p} p-1={self.pm1 or '-'} p+1={self.pp1 or '-'} "
                f"q={'CAV' if self.q else '-'} q+1={'CAV' if self.qp1 else '-'}")


@dataclass(frozen=True)
class Domain:
    """Ranges of the state at the decision instant (SI units; SPEC §1 coordinates).

    Defaults are the paper's ranges: mainline speeds 60–100 km/h (§3.1, §3.2.2), ramp
    speeds up to v_ramp, R on the ramp upstream of the acceleration lane, mainline
    vehicles across the control zone and the acceleration lane, every initial same-lane
    gap ≥ S_safe and recoverable by comfortable braking.  ``post_merge`` is how long after
    t_merge ``gap.continuous`` looks: as long as the plan holds its vehicles.
    """

    R_x: tuple[F, F] = (F(-390), F(-1))
    R_v: tuple[F, F] = (F(10), DEFAULT.v_ramp)
    main_x: tuple[F, F] = (F(-700), F(300))
    main_v: tuple[F, F] = (DEFAULT.v_min, DEFAULT.v_max)
    post_merge: F = DEFAULT.plan_hold  # as long as the plan holds its vehicles

    def describe(self, P: Params = DEFAULT) -> dict:
        d = {k: [float(a) for a in v] if isinstance(v, tuple) else float(v) for k, v in asdict(self).items()}
        d["initial_gaps"] = (f">= S_safe = {float(P.S_safe)} m in every lane (bumper to bumper), and a "
                             "follower closing in can keep S_safe braking at its comfortable decel: "
                             "gap - S_safe >= (v_f - v_l)^2 / (2 decel_f)")
        d["inner_lane"] = "CAV only"
        d["vehicles"] = "R; p with p-1, p+1 (outer) and q, q+1 (inner) each present or absent; every type"
        d["heavy_flow"] = f"p-1 to p+1 within {float(P.heavy_span)} m (Params.heavy_span)"
        d["time"] = f"continuous, t in [0, t_merge + {float(self.post_merge)} s]"
        d["unplanned_traffic"] = ("vehicles a plan leaves out keep their lane and speed (the replay's "
                                  "runtime monitor hands the plan back, before a planned lane change if "
                                  "need be, when that fails: DEVIATIONS Ref-12)")
        return d


def shapes() -> list[Shape]:
    """Every structurally different neighbourhood the case logic distinguishes.

    Indices are stable (reports, mutants and ``--shapes`` name shapes by index): the
    ramp-adjust shapes with a p−1 come last, after the 45 of earlier versions.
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
    return out


def neighbourhood(shape: Shape, x: Callable[[str], Num], v: Callable[[str], Num]) -> Neighbourhood:
    """The shape's vehicles in their roles (absent ones None), state by name: ``x(name)``,
    ``v(name)`` — z3 variables for the proofs, exact values for a re-check."""
    def veh(name: str, vtype: str | None, lane: str) -> Vehicle | None:
        return Vehicle(name, vtype, lane, x(name), v(name)) if vtype else None

    return Neighbourhood(veh("R", shape.R, "ramp"), veh("p", shape.p, "outer"),  # type: ignore[arg-type]
                         veh("pm1", shape.pm1, "outer"), veh("pp1", shape.pp1, "outer"),
                         veh("q", "CAV" if shape.q else None, "inner"),
                         veh("qp1", "CAV" if shape.qp1 else None, "inner"))


def symbolic_state(shape: Shape, dom: Domain, P: Params = DEFAULT) -> tuple[Neighbourhood, list[z3.BoolRef]]:
    """z3 variables for the shape's vehicles and the domain constraints on them."""
    nb = neighbourhood(shape, lambda n: z3.Real(f"{n}.x"), lambda n: z3.Real(f"{n}.v"))
    return nb, conditions(SymArith([]), nb, dom, P)


def conditions(ar: Arith, nb: Neighbourhood, dom: Domain, P: Params = DEFAULT) -> list[Bool]:
    """The domain as conditions on a neighbourhood: z3 constraints over ``SymArith``,
    plain truth values over ``ExactArith`` (the one definition both use)."""
    S = ar.num(P.S_safe)

    def rng(e: Num, lo: F, hi: F) -> list[Bool]:
        return [ar.ge(e, ar.num(lo)), ar.le(e, ar.num(hi))]

    def apart(lead: Vehicle, follow: Vehicle) -> list[Bool]:
        # S_safe, and a follower closing in can still keep it by braking comfortably
        # (g − S ≥ Δv² / 2b_f): a state on a collision course no controller can undo
        # — e.g. p+1 1.3 m behind p and 8 m/s faster — is not admissible.
        g, dv = lead.x - ar.num(P.types[lead.vtype].length) - follow.x, follow.v - lead.v
        return [ar.ge(g, S), recoverable(ar, P, g, dv, ar.num(P.types[follow.vtype].decel))]

    R, p, pm1, pp1, q, qp1 = nb.R, nb.p, nb.pm1, nb.pp1, nb.q, nb.qp1
    cs = rng(R.x, *dom.R_x) + rng(R.v, *dom.R_v)
    for v in (p, pm1, pp1, q, qp1):
        if v is not None:
            cs += rng(v.x, *dom.main_x) + rng(v.v, *dom.main_v)
    if pm1 is not None:
        cs += apart(pm1, p)
    if pp1 is not None:
        cs += apart(p, pp1)
    if q is not None:
        cs.append(ar.ge(q.x, p.x))  # q: the nearest inner vehicle at or ahead of p (Fig. 2)
    if qp1 is not None:
        cs.append(ar.lt(qp1.x, p.x))
    if q is not None and qp1 is not None:
        cs += apart(q, qp1)
    return cs
