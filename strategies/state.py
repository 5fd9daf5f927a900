"""The traffic state at the decision instant t = 0 and the §3.2.1 selection of p."""

from __future__ import annotations

from dataclasses import dataclass

from .arith import Arith, Bool, Num
from .params import Params
from .plan import VehiclePlan


@dataclass(frozen=True)
class Vehicle:
    """One vehicle at t = 0: front bumper x (SPEC §1), speed v, type CAV/CAT."""

    id: str
    vtype: str
    lane: str
    x: Num
    v: Num


@dataclass(frozen=True)
class Committed:
    """A vehicle whose motion from now on is another decision's: a plan already running
    or decided before R's in the same round (``strategies.zone``), or a waiting ramp
    vehicle's ``fallback``.  Its trajectory and lanes are seen from now (t = 0); it
    follows them until ``until`` (s from now, its plan's release; None: for good)."""

    plan: VehiclePlan
    until: Num | None = None


@dataclass(frozen=True)
class MergeState:
    """Everything the roadside unit knows when it plans for the ramp vehicle R."""

    R: Vehicle
    outer: tuple[Vehicle, ...]  # any order
    inner: tuple[Vehicle, ...]
    # Vehicles no plan may include (SPEC §4 ``actions``: a scripted vehicle is traffic
    # outside every plan); they still count as traffic every plan is checked against.
    fixed: frozenset[str] = frozenset()
    # Vehicles on other decisions (``Committed``): never part of R's plan, and checked
    # against along their own trajectories, not at constant speed.  A committed
    # mainline vehicle is also listed in ``outer`` / ``inner`` at its present state.
    committed: tuple[Committed, ...] = ()

    @property
    def untouchable(self) -> frozenset[str]:
        """Ids no plan for R may include: ``fixed`` and ``committed``."""
        return self.fixed | {c.plan.id for c in self.committed}


@dataclass(frozen=True)
class Neighbourhood:
    """The vehicles one merge coordinates (Fig. 2, 5, 6): p with outer-lane leader
    p−1 and follower p+1, and the inner-lane vehicles q (ahead of p) and q+1 (behind).

    Without p (``gap``) it is the gap of ``gap.accept`` (SPEC §2): R with the outer-lane
    vehicles that would lead (``pm1``) and follow (``pp1``) it after its merge, either
    or both absent, and no inner-lane vehicle; ``match``: R takes the gap only once it
    has reached its target speed v* (``accept``), not as early as Eq (15) allows."""

    R: Vehicle
    p: Vehicle | None
    pm1: Vehicle | None
    pp1: Vehicle | None
    q: Vehicle | None
    qp1: Vehicle | None
    match: bool = False


def gap(R: Vehicle, lead: Vehicle | None, follow: Vehicle | None, match: bool = False) -> Neighbourhood:
    """The neighbourhood of ``gap.accept``: R between ``lead`` and ``follow`` (outer lane)."""
    return Neighbourhood(R, None, lead, follow, None, None, match)


def gaps(state: MergeState) -> list[Neighbourhood]:
    """Every gap of the outer lane, front to back (before the first vehicle, between
    each two, after the last; one empty gap on an empty lane), each first as early as
    Eq (15) allows, then at R's target speed (``match``)."""
    row: list[Vehicle | None] = [None, *sorted(state.outer, key=lambda v: (-float(v.x), v.id)), None]
    return [gap(state.R, a, b, m) for a, b in zip(row, row[1:], strict=False) for m in (False, True)]


def t_normal(ar: Arith, R: Vehicle) -> Num:
    """t_r^normal of Eq (19): |x_R| / v_0 while R is upstream of the acceleration lane, else 0.
    Undefined for R at rest upstream (``reaches``: reference does not plan then, Ref-15)."""
    if ar.decide(ar.lt(R.x, ar.num(0)), "R.upstream"):
        return ar.div(-R.x, R.v, "(19)")
    return ar.num(0)


def reaches(ar: Arith, R: Vehicle) -> Bool:
    """R's nominal run (§3.2.1) reaches the acceleration lane: R is on it already, or
    moving (v_0 > 0) — where t_r^normal of Eq (19) is defined."""
    zero = ar.num(0)
    return ar.or_(ar.le(zero, R.x), ar.lt(zero, R.v))


def ramp_arrival(ar: Arith, P: Params, R: Vehicle, v_target: Num) -> tuple[Num, Num, Num]:
    """R's nominal run (§3.2.1, Eq (13), (14), (19)): original speed v_0 to the start of
    the acceleration lane, then the predetermined (maximum) acceleration until it
    matches ``v_target``.  Returns (t_r^normal, t_r, x_R(t_merge))."""
    a = ar.num(P.types[R.vtype].accel)
    x_start = ar.max(R.x, ar.num(0))  # R may already be on the acceleration lane
    t_n = t_normal(ar, R)
    t_accel = ar.div(v_target - R.v, a, "(13)")
    x_merge = x_start + ar.div(v_target * v_target - R.v * R.v, 2 * a, "(14)")
    return t_n, t_n + t_accel, x_merge


def scored(ar: Arith, R: Vehicle, veh: Vehicle) -> Bool:
    """Does §3.2.1 score ``veh``: R's nominal run reaches the acceleration lane and
    ``veh`` moves (its arrival time at its own speed is defined)?"""
    return ar.and_(reaches(ar, R), ar.lt(ar.num(0), veh.v))


def arrival_offset(ar: Arith, P: Params, R: Vehicle, veh: Vehicle) -> Num:
    """§3.2.1: t_r − t_m, R's arrival at its preset merging point minus the time ``veh``
    reaches that point at its original speed.  Where ``scored`` fails the value is
    arbitrary but defined (the divisors are replaced by 1, branch-free), so that it can
    stand in a condition over any arithmetic; ``candidates`` does not use it there."""
    one = ar.num(1)
    ok = scored(ar, R, veh)
    R1 = Vehicle(R.id, R.vtype, R.lane, R.x, ar.ite(ok, R.v, one))
    _, t_r, x_m = ramp_arrival(ar, P, R1, veh.v)
    return t_r - ar.div(x_m - veh.x, ar.ite(ok, veh.v, one), "§3.2.1")


def candidates(ar: Arith, P: Params, state: MergeState) -> list[Vehicle]:
    """Outer-lane vehicles ordered by §3.2.1: smallest |t_r − t_m| first (ties: the
    vehicle further ahead, then the id).  A vehicle ``scored`` fails for (at rest, or
    every vehicle when R rests upstream of the acceleration lane) has no arrival time:
    it comes after every scored one (Ref-15)."""
    def score(veh: Vehicle) -> float:
        if not ar.decide(scored(ar, state.R, veh), "§3.2.1.scored"):
            return float("inf")
        return abs(float(arrival_offset(ar, P, state.R, veh)))

    ranked = [(score(veh), -float(veh.x), veh.id, veh) for veh in state.outer]
    ranked.sort(key=lambda s: s[:3])
    return [s[3] for s in ranked]


def first_candidate(ar: Arith, P: Params, R: Vehicle, p: Vehicle, others: list[Vehicle]) -> Bool:
    """§3.2.1 puts p strictly before every vehicle of ``others`` (``candidates``' order,
    as a condition: the search for states that ``plan`` really hands to p)."""
    d = arrival_offset(ar, P, R, p)
    return ar.and_(scored(ar, R, p), *[ar.or_(ar.not_(scored(ar, R, w)), ar.lt(d * d, e * e))
                                       for w, e in ((w, arrival_offset(ar, P, R, w)) for w in others)])


def neighbourhood(state: MergeState, p: Vehicle) -> Neighbourhood:
    """p's neighbours by position: p−1 the nearest outer vehicle ahead, p+1 behind;
    q the nearest inner vehicle whose front is at or ahead of p's, q+1 the nearest behind."""
    # Each position converted once: over exact numbers float() is costly, and the
    # experiment asks this for every candidate of every decision (``in_domain``).
    px = float(p.x)
    outer = [(float(v.x), v) for v in state.outer if v.id != p.id]
    inner = [(float(v.x), v) for v in state.inner]

    def nearest(xs: list[tuple[float, Vehicle]], sign: float) -> Vehicle | None:
        return min(xs, key=lambda e: sign * e[0])[1] if xs else None  # first of equals, as before

    return Neighbourhood(
        R=state.R,
        p=p,
        pm1=nearest([e for e in outer if e[0] > px], 1.0),
        pp1=nearest([e for e in outer if e[0] <= px], -1.0),
        q=nearest([e for e in inner if e[0] >= px], 1.0),
        qp1=nearest([e for e in inner if e[0] < px], -1.0),
    )
