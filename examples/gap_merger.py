"""A plain gap-acceptance merger, as a user of mergeproof might write one.

Nobody cooperates: the ramp vehicle R keeps its speed v_0 and merges into a gap of the
outer lane as soon as its whole body is on the acceleration lane (x = L_R), if

* it is fast enough for Eq (15) (v_0 >= v_min), and
* the gap's leader l is no slower than R and, at the merge instant, far enough ahead
  for R's braking room behind it (``shield.room_spacing`` plus ``plan_margin``), and
* the gap's follower f is, at the merge instant, at least S_safe + ``plan_margin``
  behind R.

The honest flaw: the follower is judged by its gap at the merge instant only.  Its
closing speed is forgotten, so a follower faster than R eats the gap after the merge
(``gap.continuous`` fails in the constant model, and ``gap.merge`` in the braking model,
where f needs room to brake).  Without a gap it takes, R falls back (the built-in
``fallback``: it comes to rest short of the lane end).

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
        room = room_spacing(ar, P, R.vtype, lead.vtype, R.v) + margin
        if not ar.decide(ar.and_(ar.le(R.v, lead.v), ar.le(room, ahead)), "gm.leader_ok"):
            return None
    if follow is not None:
        behind = x_m - L - (follow.x + follow.v * t_m)
        # The flaw: the gap at the merge instant only, not where f's speed takes it next.
        if not ar.decide(ar.le(ar.num(P.S_safe) + margin, behind), "gm.follower_ok"):
            return None
    vp = VehiclePlan(R.id, R.vtype, "ramp", Trajectory.constant(ar, R.x, R.v), t_m, "outer")
    return Plan("gap_merger", PATH, True, (vp,), merge_time=t_m, merge_x=x_m,
                order={"ramp": (R.id,), "outer": (R.id,)}, v_merge=R.v)


#: Gaps only (no cooperative vehicle p); plans taken as they are (no whole-state checks),
#: followed blind in a replay (no runtime shield).
CONTROLLER = Controller("gap_merger", decide, cooperates=False, gaps=True)
