"""The zone coordinator: a decision for every ramp vehicle of the roadside unit's zone.

The paper's roadside unit plans every vehicle in its jurisdiction (§3.2).  ``coordinate``
decides the ramp vehicles it is given front to back, each by ``controllers.plan`` over
the whole state, and chains them: every decision is ``Committed`` before the next one
is made, and so is every running plan the caller hands in.  A new plan is taken only
if ``safety.traffic_conditions`` holds against each committed vehicle along its own
trajectory and lanes until its release — the same closed-form pair check, sound by
the same pair lemma (``verify.core.pair``), as against traffic at constant speed.  So
two plans running side by side are held to the standard of one, and no other rule
decides who merges: a ramp vehicle without a plan follows ``fallback``, which rests it
at the start of the acceleration lane (``accept.wait_at``), so that a later
``gap.accept`` has the whole lane to speed it up to the speed it merges at.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

from .arith import FLOAT, Arith, Num
from .controllers import Admit, Controller, plan
from .kinematics import Trajectory
from .params import DEFAULT, Params
from .plan import Plan, VehiclePlan
from .safety import horizon
from .state import Committed, MergeState, Vehicle


@dataclass(frozen=True)
class Zone:
    """The roadside unit's state at one instant: the ramp vehicles to decide now, the
    mainline, and the vehicles already on decisions (running plans, waiting ramp
    vehicles on ``fallback``), seen from now (``seen_from``)."""

    ramp: tuple[Vehicle, ...]
    outer: tuple[Vehicle, ...]
    inner: tuple[Vehicle, ...]
    committed: tuple[Committed, ...] = ()
    fixed: frozenset[str] = frozenset()


def release(ar: Arith, P: Params, p: Plan, hold: Num | None = None) -> Num | None:
    """When ``p`` hands its vehicles back to their own driving (s after its decision):
    its last breakpoint or lane change, and not before t_merge + ``hold`` (default
    ``P.plan_hold``, the horizon H its gaps are checked to).  None for ``fallback``,
    which is followed until the next decision replaces it."""
    if p.merge_time is None:
        return None
    if hold is None:
        H = horizon(ar, P, p)
    else:
        H = p.merge_time + ar.num(hold)
    assert H is not None
    for vp in p.vehicles:
        for t0, _ in vp.traj.segments:
            H = ar.max(H, t0)
        if vp.lane_change is not None:
            H = ar.max(H, vp.lane_change)
    return H


def seen_from(ar: Arith, P: Params, vp: VehiclePlan, tau: Num) -> VehiclePlan:
    """``vp`` seen ``tau`` s after its decision (time 0 = then): its state then, the
    accelerations still to come, and its lane change, if it is not over yet (one
    simulation step after its instant, as ``safety.lane_occupancy`` widens it)."""
    ps = vp.traj.pieces(ar)
    cur = ps[-1]
    for pc in ps[:-1]:
        if ar.decide(ar.lt(tau, pc.t1), "zone.piece"):
            cur = pc
            break
    later = tuple((t0 - tau, a) for t0, a in vp.traj.segments if ar.decide(ar.lt(tau, t0), "zone.later"))
    traj = Trajectory(cur.position(ar, tau), cur.speed(ar, tau), ((ar.num(0), cur.a), *later))
    if vp.lane_change is None:
        return replace(vp, traj=traj)
    if ar.decide(ar.le(vp.lane_change + ar.num(P.step), tau), "zone.changed"):
        return VehiclePlan(vp.id, vp.vtype, vp.to_lane or vp.lane, traj)
    return replace(vp, traj=traj, lane_change=vp.lane_change - tau)


def commit(ar: Arith, P: Params, p: Plan, hold: Num | None = None) -> tuple[Committed, ...]:
    """The vehicles of a decision just taken, as the next decisions see them."""
    until = release(ar, P, p, hold)
    return tuple(Committed(vp, until) for vp in p.vehicles)


def coordinate(zone: Zone, controller: str | Controller, P: Params = DEFAULT, ar: Arith = FLOAT,
               hold: Num | None = None, admit: Admit | None = None, budget: int | None = None
               ) -> tuple[Plan, ...]:
    """One decision per vehicle of ``zone.ramp``, front to back (the order of the
    result); each is ``controllers.plan`` against the committed vehicles and the ones
    decided before it in this round (``hold``, ``admit``, ``budget``: as the caller runs
    plans, ``release`` and ``controllers.plan``)."""
    committed = list(zone.committed)
    out: list[Plan] = []
    for R in sorted(zone.ramp, key=lambda v: (-float(v.x), v.id)):
        state = MergeState(R, zone.outer, zone.inner, zone.fixed, tuple(committed))
        p = plan(state, controller, P, ar, admit, budget)
        out.append(p)
        committed.extend(commit(ar, P, p, hold))
    return tuple(out)


__all__ = ["Zone", "commit", "coordinate", "release", "seen_from"]
