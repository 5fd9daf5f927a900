"""One run of the paper's experiment (§4): a flow combination under one strategy in SUMO.

``none``: every vehicle is IDM + LC2013 (Table 1 vTypes of ``scenarios.replay``).

``preemptive``: the ``reference`` controller manages every ramp vehicle.  Choices (the
paper fixes none of them; every mechanism is counted in ``stats.ControlStats``):

* Decision point ``CONTROL_X`` = −300 m on the ramp.  Front to back, every ramp vehicle
  past it that is in no plan is R and is handed to the controller (every
  ``REPLAN_PERIOD`` s until a plan is adopted) with every mainline vehicle at
  x ≤ ``MAIN_ZONE_HI``; FIFO: a ramp vehicle behind an unplanned one waits
  (``waited_behind``).  Every such state is checked with ``strategies.domain.in_domain``
  and counted (``out_of_domain``, ``adopted_out_of_domain``) — SPEC §3 (``decide``).
* The candidates p are tried in the §3.2.1 order; a candidate's plan is
  ``strategies.controllers.decide`` and must keep ``strategies.safety.traffic_conditions``
  against the whole state, as in ``strategies.controllers.plan``.  When none is adopted,
  ``fail_reasons`` names the first failing check of the §3.2.1 p (``decide.why_not``,
  through ``strategies``' own functions).  A plan is adopted only if
  - it names no other plan's ramp vehicle (``rejected_locked``);
  - every running plan keeps its guarantees (``plans.compatible``): each of its vehicles
    keeps the controller's check spacing to each vehicle of the new plan in every shared
    lane up to the earlier release, closed form — mainline vehicles of a running plan may
    be taken over by the new one (``takeovers``) only under this check (``rejected_cross``);
  - the shield would not hand it back at once: every vehicle passes the monitor for its
    first step (``rejected_entry``), and it would make the plan's lane changes on the
    predicted state (``rejected_gate``, ``decide.gates_ok``);
  - R could still stop before the lane end if its merge is not made (``rejected_late``),
    no mainline vehicle is slowed below v_min (``rejected_slow``), and it ends within
    ``MAX_PLAN_TIME`` (``rejected_long``).
  At most ``MAX_CANDIDATES`` candidates are tried per decision (``candidate_cap``).
* A plan is followed exactly by its vehicles (speed mode 32, lane-change mode 0,
  ``setSpeed`` each step from per-step samples, lane changes at the planned instants with
  the replay's ``moveTo`` fix) until ``RELEASE_AFTER`` s after its last breakpoint / lane
  change, and at least to t_merge + min(plan_hold, ``HOLD_CAP``).
* The proved runtime shield of ``strategies.shield`` (SPEC §7, one implementation with the
  replay) guards every step (``driver``, ``shielding``): every vehicle under a plan is
  monitored against every vehicle ahead in its lane; a braking answer brakes it at b_f and
  hands the plan back; planned lane changes are made only under the shield's entry
  conditions; a vehicle returns to IDM + LC2013 only in Inv with everyone ahead, else it
  brakes under the shield until it is.  Interventions are counted by reason (``shield``,
  ``stats.SHIELD_REASONS``).  Released vehicles closer than IDM's desired gap get a relaxed
  IDM headway (``relaxed``).
* No adoptable plan with any candidate: the gaps of the outer lane, front to back
  (``gap.accept``, a case of ``reference`` proved like the others), under the same checks.
  Fallback (nothing adoptable): R follows ``reference``'s ``fallback`` (``waiting``: the
  planned speed one step on, SUMO's safe speed behind a ramp leader may only lower it) and
  never changes lanes on its own; it is asked again every second.  Every merge is made on
  an adopted plan and counted by its path (``merged_paths``: SPEC §3 ``merge.proved``).

Measurements (``measure``): delay Eq (33)–(34) over the measured section beside SUMO's
tripinfo ``timeLoss``; average speed Eq (35), also per 30 s bin for Fig. 13; fuel;
emergency braking (a speed drop in one step beyond the type's decel × step); collisions:
SUMO's (contact only), once per pair.

Modules by job: ``run`` (``RunSpec``, SUMO options, ``run``, the step loop), ``driver``
(SUMO actuation of plans and the shield), ``shielding`` (the shield on SUMO states),
``decide`` (one decision), ``plans`` (running plans side by side), ``bookkeeping`` (ramp
order, merges, relaxed headways), ``waiting`` (fallback), ``measure``, ``stats``, ``observe``.
"""

from __future__ import annotations

from scenarios.experiment.bookkeeping import CONTROL_X
from scenarios.experiment.driver import Preemptive
from scenarios.experiment.measure import crossing, free_flow_time, mean_delay, mean_speed, section
from scenarios.experiment.plans import compatible, handover_ok, rebase
from scenarios.experiment.run import STRATEGIES, TIMING_KEYS, RunSpec, run
from scenarios.experiment.stats import SHIELD_REASONS, ControlStats

__all__ = [
    "CONTROL_X", "SHIELD_REASONS", "STRATEGIES", "TIMING_KEYS", "ControlStats", "Preemptive", "RunSpec",
    "compatible", "crossing", "free_flow_time", "handover_ok", "mean_delay", "mean_speed", "rebase", "run",
    "section",
]
