"""Ramp vehicles at rest on the acceleration lane, and whether a gap was there to take.

Issue 10's target: no ramp vehicle stops on the acceleration lane while the outer lane
has a gap it could take.  A ramp vehicle R is *at rest* in a step when SUMO would call
it halting (v ≤ ``HALT``) on the acceleration lane (0 ≤ x ≤ L_b).  The outer lane then
has a gap R *could take* when R, put into the outer lane where it stands, at rest, is
safe there in both traffic models (SPEC §7) without anyone's help:

* ``braking``: it would be in the shield's invariant with both its neighbours
  (``strategies.shield.room_ok``, Room_ρ) — the leader l far enough ahead that R,
  speeding up at A_R for a reaction step, can still stop behind it, and the follower f
  far enough back to brake to rest behind R;
* ``constant``: speeding up from rest at A_R, R keeps S_safe to f at f's constant speed
  v_f until it is as fast: g_f − v_f²/(2 A_R) ≥ S_safe (Eq (14)); l, no slower than R
  until R reaches it, only pulls away.

A gap short of that is no gap a merge from rest could take without cooperation.

Per strategy, over the measured window: the ramp vehicles that came to rest, those of
them that saw such a gap while at rest, and the seconds of both.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from mergeproof.strategies.arith import FLOAT
from mergeproof.strategies.params import Params
from mergeproof.strategies.shield import room_ok

HALT = 0.1  # m/s: SUMO's halting speed (its "halting" counts and the ssm device use it)


@dataclass
class Stops:
    """Steps at rest on the acceleration lane per ramp vehicle, and steps with a gap."""

    at_rest: dict[str, int] = field(default_factory=dict)
    with_gap: dict[str, int] = field(default_factory=dict)


def takeable(P: Params, vtypes: dict[str, str], R: str, x_R: float,
             outer: list[tuple[float, float, str]]) -> bool:
    """R at rest at ``x_R`` would be in Room_ρ with its outer-lane neighbours (``outer``:
    (x, v, id) of the outer lane, front bumpers, ascending)."""
    t_R = vtypes[R]
    lead = next(((x, v, vid) for x, v, vid in outer if x > x_R), None)
    follow = next(((x, v, vid) for x, v, vid in reversed(outer) if x <= x_R), None)
    if lead is not None:
        x_l, v_l, l_id = lead
        t_l = vtypes[l_id]
        g = x_l - float(P.types[t_l].length) - x_R
        if not room_ok(FLOAT, P, t_R, t_l, g, 0.0, v_l):
            return False
    if follow is not None:
        x_f, v_f, f_id = follow
        g = x_R - float(P.types[t_R].length) - x_f
        if not room_ok(FLOAT, P, vtypes[f_id], t_R, g, v_f, 0.0):
            return False
        if g - v_f * v_f / (2.0 * float(P.types[t_R].accel)) < float(P.S_safe):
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
