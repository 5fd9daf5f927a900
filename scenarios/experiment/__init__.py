"""One run of the paper's experiment (§4): a flow combination under one strategy in SUMO.

``none``: every vehicle is IDM + LC2013 (Table 1 vTypes of ``scenarios.replay``).

``preemptive``: the ``reference`` controller manages every ramp vehicle.  Choices (the
paper fixes none of them; every mechanism is counted in ``stats.ControlStats``):

* Decision point ``CONTROL_X`` = −300 m on the ramp.  Every ramp vehicle past it that is
  in no plan is decided by the zone coordinator (``strategies.zone.coordinate``) as soon
  as it is due (every ``REPLAN_PERIOD`` s until it has a plan), all due ones in one
  round, front to back, with every mainline vehicle at x ≤ ``MAIN_ZONE_HI``.  Each
  decision chains against every vehicle already on a decision (running plans until their
  release, waiting ramp vehicles on ``fallback``, vehicles braking under the shield):
  ``strategies.safety.traffic_conditions`` along their trajectories (``decide``).  Every
  state is checked with ``strategies.domain.in_domain`` and counted (``out_of_domain``,
  ``adopted_out_of_domain``) — SPEC §3.
* The experiment only narrows the controller's choice (``controllers.plan``'s ``admit``
  and ``budget``; whatever it takes is a checked candidate plan, a gap or ``fallback``):
  the shield would not hand the plan back at once (``rejected_entry``) and would make
  its lane changes on the predicted state, with an allowance for traffic on no plan
  (``rejected_gate``, ``decide.gates_ok``, ``PREDICT_DRIFT``, ``PREDICT_FLOOR``); no
  mainline vehicle is slowed below v_min (``rejected_slow``); it ends within
  ``MAX_PLAN_TIME`` (``rejected_long``); at most ``MAX_CANDIDATES`` candidates.
* Running plans revalidated: every second, a plan whose ramp vehicle is still on the
  ramp lane and has not started its change is asked ``gates_ok`` again on what is
  observed; a plan it refuses now is ended (a hand-back, ``replanned``) and R decided
  again at once, while it still has the lane ahead of it (``bookkeeping.revalidate``).
* Lanes held in the zone: no vehicle changes lanes on its own before ``MAIN_ZONE_HI``
  (lane-change mode 0 from its departure; LC2013's again past it,
  ``bookkeeping.hold_lanes``).  The lane changes in the zone are the plans' (the lc.*
  cases), as the proofs' traffic models have it (SPEC §7: traffic outside a plan keeps
  its lane); LC2013's keep-right changes had filled the gaps plans merged into.
* A plan is followed exactly by its vehicles (speed mode 32, lane-change mode 0,
  ``setSpeed`` each step from per-step samples, lane changes at the planned instants with
  the replay's ``moveTo`` fix) until its release (``strategies.zone.release``): its
  last breakpoint / lane change, at least t_merge + plan_hold (the proofs' horizon).
* The proved runtime shield of ``strategies.shield`` (SPEC §7, one implementation with the
  replay) guards every step (``driver``, ``shielding``): every vehicle under a plan is
  monitored against every vehicle ahead in its lane; a braking answer brakes it at b_f and
  hands the plan back; planned lane changes are made only under the shield's entry
  conditions; a vehicle leaves the shield only in Inv with everyone ahead, else it brakes
  under it until it is — a mainline vehicle to IDM (+ LC2013 past the zone), a ramp vehicle to ``fallback``
  (IDM braked ramp vehicles beyond Table 1 decel for the lane end or a ramp vehicle
  stopping ahead).  Interventions are counted by reason (``shield``,
  ``stats.SHIELD_REASONS``).  Released vehicles closer than IDM's desired gap, or closing
  in, get a relaxed IDM headway (``relaxed``).
* No adoptable plan with any candidate: the gaps of the outer lane, front to back
  (``gap.accept``, a case of ``reference`` proved like the others), under the same checks.
  Fallback (nothing adoptable): R follows ``reference``'s ``fallback`` (``waiting``: the
  planned speed one step on, SUMO's safe speed behind a ramp leader may only lower it) and
  never changes lanes on its own; it is asked again every second.  Every merge is made on
  an adopted plan and counted by its path (``merged_paths``); a ramp vehicle off the ramp
  lane on no plan would be counted in ``unplanned_merges`` (SPEC §3 ``merge.proved``).

Measurements (``measure``): delay Eq (33)–(34) over the measured section beside SUMO's
tripinfo ``timeLoss``; average speed Eq (35), also per 30 s bin for Fig. 13; fuel;
emergency braking (a speed drop in one step beyond the type's decel × step); collisions:
SUMO's (contact only), once per pair.

Modules by job: ``run`` (``RunSpec``, SUMO options, ``run``, the step loop), ``driver``
(SUMO actuation of plans and the shield), ``shielding`` (the shield on SUMO states),
``decide`` (one round of the zone coordinator), ``bookkeeping`` (who is due, merges,
relaxed headways), ``waiting`` (fallback), ``measure``, ``stats``, ``observe``.
"""

from __future__ import annotations

from mergeproof.scenarios.experiment.decide import CONTROL_X
from mergeproof.scenarios.experiment.driver import Preemptive
from mergeproof.scenarios.experiment.measure import crossing, free_flow_time, mean_delay, mean_speed, section
from mergeproof.scenarios.experiment.run import STRATEGIES, TIMING_KEYS, RunSpec, run
from mergeproof.scenarios.experiment.stats import SHIELD_REASONS, ControlStats

__all__ = [
    "CONTROL_X", "SHIELD_REASONS", "STRATEGIES", "TIMING_KEYS", "ControlStats", "Preemptive", "RunSpec",
    "crossing", "free_flow_time", "mean_delay", "mean_speed", "run", "section",
]
