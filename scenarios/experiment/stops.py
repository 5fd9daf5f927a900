"""Ramp vehicles at rest on the acceleration lane, and whether a gap was there to take.

Issue 10's target: no ramp vehicle stops on the acceleration lane while the outer lane
has a gap it could take.  A ramp vehicle R is *at rest* in a step when SUMO would call
it halting (v ≤ ``HALT``) on the acceleration lane (0 ≤ x ≤ L_b).  The outer lane then
has a gap R *could take* when R, put into the outer lane where it stands and speeding
up from rest at A_R to its leader's speed (v_max without one), keeps the shield's
invariant Room_ρ (``strategies.shield.rooms_hold``) with both its neighbours there at
every instant, each neighbour at its present speed (SPEC §7: Room_ρ is what the
braking model needs, along the constant model's prediction): R can stop behind its
leader l at any moment, and the follower f can brake to rest behind R at any moment.
The lane end and the paper's merge-speed floor (Eq (15)) are left out: this is the
physics of the gap, not ``gap.accept``'s own rule, so a stop with such a gap is a merge
the controller's rules (or its timing) left on the table.

Per strategy, over the measured window: the ramp vehicles that came to rest, those of
them that saw such a gap while at rest, and the seconds of both.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from mergeproof.strategies.arith import FLOAT
from mergeproof.strategies.kinematics import Trajectory
from mergeproof.strategies.params import Params
from mergeproof.strategies.shield import rooms_hold

HALT = 0.1  # m/s: SUMO's halting speed (its "halting" counts and the ssm device use it)


@dataclass
class Stops:
    """Steps at rest on the acceleration lane per ramp vehicle, and steps with a gap."""

    at_rest: dict[str, int] = field(default_factory=dict)
    with_gap: dict[str, int] = field(default_factory=dict)


def takeable(P: Params, vtypes: dict[str, str], R: str, x_R: float,
             outer: list[tuple[float, float, str]]) -> bool:
    """R at rest at ``x_R`` could take the gap of ``outer`` ((x, v, id), front bumpers,
    ascending) around it (module docstring)."""
    t_R = vtypes[R]
    lead = next(((x, v, vid) for x, v, vid in outer if x > x_R), None)
    follow = next(((x, v, vid) for x, v, vid in reversed(outer) if x <= x_R), None)
    v_star = float(P.v_max) if lead is None else min(float(P.v_max), lead[1])
    a_R = float(P.types[t_R].accel)
    me = Trajectory(x_R, 0.0, ((0.0, a_R), (v_star / a_R, 0.0)))
    if lead is not None:
        x_l, v_l, l_id = lead
        t_l = vtypes[l_id]
        if not rooms_hold(FLOAT, P, Trajectory.constant(FLOAT, x_l, v_l), me, float(P.types[t_l].length),
                          0.0, None, t_R, t_l):
            return False
    if follow is not None:
        x_f, v_f, f_id = follow
        if not rooms_hold(FLOAT, P, me, Trajectory.constant(FLOAT, x_f, v_f), float(P.types[t_R].length),
                          0.0, None, vtypes[f_id], t_R):
            return False
    return True


def observe(st: Stops, P: Params, vtypes: dict[str, str], resting: list[tuple[str, float]],
            outer: list[tuple[float, float, str]]) -> None:
    """One step: ``resting`` (id, x) are the ramp vehicles at rest on the acceleration lane."""
    outer.sort()
    for R, x_R in resting:
        st.at_rest[R] = st.at_rest.get(R, 0) + 1
        if takeable(P, vtypes, R, x_R, outer):
            st.with_gap[R] = st.with_gap.get(R, 0) + 1


def summary(st: Stops, dt: float) -> dict[str, Any]:
    """Vehicles and seconds at rest, and of those with a gap to take."""
    return {"vehicles": len(st.at_rest), "seconds": round(sum(st.at_rest.values()) * dt, 1),
            "with_gap_vehicles": len(st.with_gap),
            "with_gap_seconds": round(sum(st.with_gap.values()) * dt, 1)}
