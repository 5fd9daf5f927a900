"""A plain gap-acceptance merger, as a user of mergeproof might write one.

Nobody cooperates: the ramp vehicle R keeps its speed v_0 and merges into a gap of the
outer lane as soon as its whole body is on the acceleration lane (x = L_R), if

* it is fast enough for Eq (15) (v_0 >= v_min), and
* the gap's leader l is, at the merge instant, far enough ahead for R's braking room
  behind it (``shield.room_spacing`` plus ``plan_margin``), and
* the gap's follower f is no faster than R and, at the merge instant, far enough
  behind for its own braking room.

The honest flaw: the leader is judged by its gap at the merge instant only.  R's
closing speed is forgotten, so behind a leader slower than R the gap shrinks after the
merge while R keeps v_0 (``gap.continuous`` fails in the constant model, and in the
braking model, where R needs more room behind a slower leader).  Without a gap it
takes, R falls back (the built-in ``fallback``: it comes to rest short of the lane end).

Written over the arithmetic interface (``mergeproof.strategies.arith``): numbers only
through ``ar``, branches only on ``ar.decide``, so ``mergeproof prove`` and ``corners``
can run it over z3 terms; ``replay`` and ``fuzz`` run the same code.  Use it as
``--controller examples.gap_merger:CONTROLLER`` from the repository's root.
"""

from __future__ import annotations

from mergeproof.strategies.arith import Arith
from mergeproof.strategies.interface import Controller
from mergeproof.strategies.kinematics import Trajectory
from mergeproof.strategies.params import Params
from mergeproof.strategies.plan import Plan, VehiclePlan
from mergeproof.strategies.shield import room_spacing
from mergeproof.strategies.state import Neighbourhood

PATH = ("take_gap",)


def decide(ar: Arith, P: Params, nb: Neighbourhood) -> Plan | None:
    """Merge into the gap between ``nb.pm1`` (leader) and ``nb.pp1`` (follower), or None."""
    R, lead, follow = nb.R, nb.pm1, nb.pp1
    zero, margin = ar.num(0), ar.num(P.plan_margin)
    L = ar.num(P.types[R.vtype].length)
    if not ar.decide(ar.le(ar.num(P.v_min), R.v), "gm.fast_enough"):
        return None
    if ar.decide(ar.lt(R.x, L), "gm.body_upstream"):
        t_m, x_m = ar.div(L - R.x, R.v, "gap_merger"), L
    else:
        t_m, x_m = zero, R.x
    if lead is not None:
        ahead = lead.x + lead.v * t_m - ar.num(P.types[lead.vtype].length) - x_m
        # The flaw: the gap at the merge instant only, not where R's speed takes it next
        # (the room is the one behind a leader no slower than R).
        room = room_spacing(ar, P, R.vtype, lead.vtype, R.v) + margin
        if not ar.decide(ar.le(room, ahead), "gm.leader_ok"):
            return None
    if follow is not None:
        behind = x_m - L - (follow.x + follow.v * t_m)
        room = room_spacing(ar, P, follow.vtype, R.vtype, follow.v) + margin
        if not ar.decide(ar.and_(ar.le(follow.v, R.v), ar.le(room, behind)), "gm.follower_ok"):
            return None
    vp = VehiclePlan(R.id, R.vtype, "ramp", Trajectory.constant(ar, R.x, R.v), t_m, "outer")
    return Plan("gap_merger", PATH, True, (vp,), merge_time=t_m, merge_x=x_m,
                order={"ramp": (R.id,), "outer": (R.id,)}, v_merge=R.v)


#: Gaps only (no cooperative vehicle p); plans taken as they are (no whole-state checks),
#: followed blind in a replay (no runtime shield).
CONTROLLER = Controller("gap_merger", decide, cooperates=False, gaps=True)
