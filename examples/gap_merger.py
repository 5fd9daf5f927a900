"""A plain gap-acceptance merger, as a user of mergeproof might write one.

Nobody cooperates.  The ramp vehicle R keeps its speed v_0 to the start of the
acceleration lane, then speeds up at its type's acceleration to the cruising speed
v* = v_max - speed_order and merges where it reaches v* (``state.ramp_arrival``: Eq
(13), (14), (19)), if its whole body is on the lane there and the lane has not ended,
into a gap of the outer lane whose

* leader l is, at the merge instant, far enough ahead for R's braking room behind it
  (``shield.room_spacing`` plus ``plan_margin``), and whose
* follower f is no faster than v* and, at the merge instant, far enough behind for its
  own braking room.

The honest flaw: the leader is judged by its gap at the merge instant only.  R's
closing speed is forgotten, so behind a leader slower than v* the gap shrinks after the
merge while R cruises on (``gap.continuous`` fails in the constant model, and in the
braking model, where R needs more room behind a slower leader).  Without a gap it
takes, R falls back (the built-in ``fallback``: it comes to rest short of the lane end
and is asked again; a CAT at rest there cannot reach v* before the lane ends).

Written over the arithmetic interface (``mergeproof.strategies.arith``): numbers only
through ``ar``, branches only on ``ar.decide``, so ``mergeproof prove`` and ``corners``
can run it over z3 terms; ``replay``, ``fuzz`` and the experiment run the same code.
Use it as ``--controller examples.gap_merger:CONTROLLER`` from the repository's root.
"""

from __future__ import annotations

from mergeproof.strategies.arith import Arith
from mergeproof.strategies.interface import Controller
from mergeproof.strategies.kinematics import Trajectory
from mergeproof.strategies.params import Params
from mergeproof.strategies.plan import Plan, VehiclePlan
from mergeproof.strategies.shield import room_spacing
from mergeproof.strategies.state import Neighbourhood, ramp_arrival, reaches

PATH = ("take_gap",)


def decide(ar: Arith, P: Params, nb: Neighbourhood) -> Plan | None:
    """Merge into the gap between ``nb.pm1`` (leader) and ``nb.pp1`` (follower), or None."""
    R, lead, follow = nb.R, nb.pm1, nb.pp1
    zero, margin = ar.num(0), ar.num(P.plan_margin)
    L, a = ar.num(P.types[R.vtype].length), ar.num(P.types[R.vtype].accel)
    v_star = ar.num(P.v_max - P.speed_order)
    if not ar.decide(ar.and_(reaches(ar, R), ar.le(R.v, v_star)), "gm.can_speed_up"):
        return None
    t_n, t_m, x_m = ramp_arrival(ar, P, R, v_star)
    if not ar.decide(ar.and_(ar.le(L, x_m), ar.le(x_m, ar.num(P.L_b))), "gm.merge_on_lane"):
        return None
    if lead is not None:
        ahead = lead.x + lead.v * t_m - ar.num(P.types[lead.vtype].length) - x_m
        # The flaw: the gap at the merge instant only, not where R's speed takes it next
        # (the room is the one behind a leader no slower than R).
        room = room_spacing(ar, P, R.vtype, lead.vtype, v_star) + margin
        if not ar.decide(ar.le(room, ahead), "gm.leader_ok"):
            return None
    if follow is not None:
        behind = x_m - L - (follow.x + follow.v * t_m)
        room = room_spacing(ar, P, follow.vtype, R.vtype, follow.v) + margin
        if not ar.decide(ar.and_(ar.le(follow.v, v_star), ar.le(room, behind)), "gm.follower_ok"):
            return None
    traj = Trajectory(R.x, R.v, ((zero, zero), (t_n, a), (t_m, zero)))
    vp = VehiclePlan(R.id, R.vtype, "ramp", traj, t_m, "outer")
    return Plan("gap_merger", PATH, True, (vp,), merge_time=t_m, merge_x=x_m,
                order={"ramp": (R.id,), "outer": (R.id,)}, v_merge=v_star)


#: Gaps only (no cooperative vehicle p); plans taken as they are (no whole-state checks),
#: followed blind in a replay (no runtime shield).
CONTROLLER = Controller("gap_merger", decide, cooperates=False, gaps=True)
