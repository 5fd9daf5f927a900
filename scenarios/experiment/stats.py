"""What the ``preemptive`` strategy counts in one run (``ControlStats``) and its summary."""

from __future__ import annotations

from collections import Counter
from dataclasses import asdict, dataclass, field
from typing import Any

# The shield's intervention reasons (``scenarios.experiment.shielding``), in report order.
SHIELD_REASONS = (
    "monitor",  # command_lane: Safe_ρ fails against a vehicle ahead, every pair in Inv
    "outside_invariant",  # command_lane: some pair ahead not in Inv (a cut-in, an uncovered leader)
    "lane_change.ahead",  # planned change not made: the mover breaks Safe_ρ in the target lane
    "lane_change.planned_follower",  # … a planned follower there would not be in Inv behind it
    "lane_change.follower",  # … its unplanned new follower would break its own Safe_ρ
    "release_held",  # a released vehicle not in Inv with everyone ahead: kept braking
)


@dataclass
class ControlStats:
    decisions: int = 0  # times a ramp vehicle was handed to ``reference``
    out_of_domain: int = 0  # of those, states outside the proofs' domain (``strategies.domain``)
    adopted_out_of_domain: int = 0  # adopted plans decided on such a state
    adopted: int = 0  # plans adopted (each merges one ramp vehicle)
    chained: int = 0  # of those, adopted beside another decision (checked along its plan)
    fallback: int = 0  # decisions with no adoptable plan: R follows ``fallback`` (``waiting``)
    no_candidate: int = 0  # no mainline vehicle at all in the control zone
    undefined: int = 0  # undefined plans refused, and fallbacks of an R at rest upstream
    rejected_entry: int = 0  # feasible plans skipped: the shield would hand them back at once
    rejected_gate: int = 0  # … the shield would refuse a lane change of theirs as predicted
    rejected_slow: int = 0  # feasible plans skipped: a mainline vehicle would end below v_min
    rejected_long: int = 0  # feasible plans skipped: last breakpoint beyond MAX_PLAN_TIME
    relaxed: int = 0  # released vehicles whose IDM headway was relaxed (post-merge gaps)
    replanned: int = 0  # running plans ended before their gate: it would refuse them now
    handed_back: int = 0  # plans the shield handed back (``shield`` counts per vehicle, so ≥ this)
    shield_brake_steps: int = 0  # vehicle-steps braked at b_f by the shield
    fallback_shield_steps: int = 0  # vehicle-steps a waiting ramp vehicle braked at b_f (shield)
    lane_failures: int = 0
    merged_plan: int = 0  # ramp vehicles that entered the outer lane on a plan
    unplanned_merges: int = 0  # ramp vehicles that left the ramp lane on no plan (SPEC §3 merge.proved: 0)
    zone_lane_changes: int = 0  # mainline lane changes on no plan inside the zone (held lanes: 0)
    ramp_vehicles_fallback: int = 0  # ramp vehicles that had at least one fallback
    max_divergence_m: float = 0.0
    shield: Counter[str] = field(default_factory=Counter)  # interventions by reason
    paths: Counter[str] = field(default_factory=Counter)  # case paths of the adopted plans
    merged_paths: Counter[str] = field(default_factory=Counter)  # … of the plans merges were made on
    fail_reasons: Counter[str] = field(default_factory=Counter)  # first failing check, §3.2.1 p
    failures: list[dict[str, Any]] = field(default_factory=list)

    def intervene(self, reason: str) -> None:
        if reason not in SHIELD_REASONS:
            raise ValueError(f"unknown shield reason {reason!r}")
        self.shield[reason] += 1

    def summary(self) -> dict[str, Any]:
        """The run's ``control`` block: every counter, the counters by key in a fixed order."""
        counters = ("shield", "paths", "merged_paths", "fail_reasons", "failures")
        out: dict[str, Any] = {k: v for k, v in asdict(self).items() if k not in counters}
        out["shield"] = {r: self.shield[r] for r in SHIELD_REASONS}
        out["paths"] = dict(sorted(self.paths.items()))
        out["merged_paths"] = dict(sorted(self.merged_paths.items()))
        out["fail_reasons"] = dict(sorted(self.fail_reasons.items(), key=lambda kv: (-kv[1], kv[0])))
        out["failures"] = self.failures[:20]
        out["max_divergence_m"] = round(self.max_divergence_m, 4)
        return out
