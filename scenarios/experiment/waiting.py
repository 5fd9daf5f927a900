"""A ramp vehicle without a plan follows ``reference``'s ``fallback`` (the proved one).

Every step, a waiting R (in no plan: its last decision fell back, or an unplanned ramp
vehicle is ahead of it) is commanded the speed ``strategies.controllers.fallback`` plans
for it one step on from its present state: it keeps its speed, then brakes to rest at
the start of the acceleration lane (``strategies.accept.wait_at``).  SUMO's
default speed mode stays on for it, so its safe speed behind a ramp vehicle ahead can
only make it slower — more conservative than the plan, never faster — and the proved
shield monitors it as it does a planned vehicle.  It never changes
lanes on its own (lane-change mode 0): every merge is a decision of ``reference``
(SPEC §3 ``merge.proved``), asked again every second.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from mergeproof.scenarios.experiment.observe import LaneRows
from mergeproof.scenarios.replay_sumo import SPEED, Results
from mergeproof.strategies.arith import FLOAT
from mergeproof.strategies.controllers import fallback_of
from mergeproof.strategies.state import Vehicle

if TYPE_CHECKING:
    from mergeproof.scenarios.experiment.driver import Preemptive


def wait(ctl: Preemptive, veh_api: Any, res: Results, rows: LaneRows) -> None:
    """One step of ``fallback`` for every waiting ramp vehicle."""
    for x_R, R in rows[0]:
        if R not in ctl.waiting or R in ctl.owner:
            continue
        step(ctl, veh_api, R, x_R, res, rows)


def step(ctl: Preemptive, veh_api: Any, R: str, x_R: float, res: Results, rows: LaneRows) -> None:
    """The speed ``fallback`` plans for ``R`` one step on from (x_R, v_R), under the
    shield's monitor against every vehicle ahead in the ramp lane, as a planned vehicle
    is (``command_lane``): a braking answer brakes it at b_f for the step
    (``fallback_shield_steps``).  Why: two ramp vehicles handed back on the lane at
    24 m/s both braked for the lane end (1400/500, seed 1); fallback's rate (3.1 m/s²)
    is not the shield's response, and SUMO's safe speed, capped at the type's decel,
    left the second 0.14 m into the first."""
    v_R = res[R][SPEED]
    R_now = Vehicle(R, ctl.vtypes[R], "ramp", x_R, v_R)
    traj = fallback_of(FLOAT, ctl.P, R_now, ctl.controller).vehicles[0].traj
    v_next = min(ctl.v_max, max(0.0, traj.speed(FLOAT, ctl.dt)))
    a = ctl.clamp_accel(R, (v_next - v_R) / ctl.dt)
    a_sh, why = ctl.shield.command(R, v_R, ctl.shield.ahead(rows, res, 0, x_R, R), a)
    if why is not None:
        ctl.stats.fallback_shield_steps += 1
        v_next = max(0.0, v_R + a_sh * ctl.dt)
    veh_api.setSpeed(R, v_next)
