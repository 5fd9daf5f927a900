"""World parameters of SPEC §1 — the single place they are defined.

Values are exact rationals (``fractions.Fraction``) so that the same numbers serve
float evaluation, exact re-checks and z3 terms without rounding.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field, fields, replace
from fractions import Fraction as F

KMH = F(10, 36)  # 1 km/h in m/s


@dataclass(frozen=True)
class VehicleType:
    """Table 1: body length L_v, maximum acceleration and deceleration (both > 0)."""

    name: str
    length: F
    accel: F
    decel: F


CAV = VehicleType("CAV", F(5), F(5, 2), F(9, 2))
CAT = VehicleType("CAT", F(7), F(3, 2), F(4))
TYPES: dict[str, VehicleType] = {"CAV": CAV, "CAT": CAT}


@dataclass(frozen=True)
class Params:
    """SPEC §1. ``S_safe`` = 2 (L_pos + L_trk), Eq (1); L_safe(v) = 2 S_safe + L_v, Eq (2)."""

    L_pos: F = F(2, 100)
    L_trk: F = F(6, 10)
    S_safe: F = F(124, 100)
    L_b: F = F(200)
    v_min: F = 60 * KMH
    v_max: F = 100 * KMH
    v_ramp: F = 60 * KMH
    step: F = F(1, 10)
    # Network extent (SPEC §1).
    main_start: F = F(-1000)
    main_end: F = F(700)
    ramp_start: F = F(-400)
    # IDM / LC2013 for uncontrolled traffic (Table 1).
    idm_min_gap: F = F(2)
    idm_tau: F = F(1)
    lc_strategic: F = F(1)
    lc_cooperative: F = F(1)
    lc_speed_gain: F = F(1)
    # The heavy-mainline-flow switch of §3.2.2 (2); the paper gives no threshold.  Flow
    # is heavy around p when p−1, p and p+1 lie within this span (front bumper of p−1
    # to front bumper of p+1): 3 vehicles in 100 m is 20 veh/km ≈ 1800 veh/h at 90 km/h.
    heavy_span: F = F(100)
    # ``reference`` plans every gap to S_safe + plan_margin and is proved against S_safe:
    # the margin absorbs the replay's tracking error (SUMO-NOTES: ~1 mm over 30 s).
    plan_margin: F = F(5, 100)
    # Ref-13: where ``reference`` orders two final speeds on purpose (a follower ends no
    # faster than its leader, Ref-2/3/5/6, R no faster than a held p), it orders them by
    # this much, so that float rounding (~1e-14 m/s) cannot reverse the order that the
    # exact arithmetic of the proofs sees, and the plan check decides alike in both.
    speed_order: F = F(1, 10**6)
    # How long after t_merge a plan keeps its vehicles; then they return to their own
    # driving (IDM).  The proofs' post-merge horizon (``verify.core.domain.Domain``).
    # Traffic outside a plan is checked at constant speed until then: over 30 s a follower
    # 1 m/s faster than R's final speed eats 30 m of a gap no IDM driver would let close,
    # and the ramp starved (DEVIATIONS Ref-11).
    plan_hold: F = F(10)
    # ``fallback``: R brakes at this comfortable rate to rest with its tail ``fallback_stop``
    # m into the acceleration lane (``strategies.accept.wait_at``).
    fallback_decel: F = F(1)
    fallback_stop: F = F(5)
    types: dict[str, VehicleType] = field(default_factory=lambda: dict(TYPES))

    def __hash__(self) -> int:
        """A value (frozen, compared field by field), so derived constants can be memoised
        on it (``shield.spacing_line``)."""
        return self.value_hash

    @functools.cached_property
    def value_hash(self) -> int:
        # Hashing two dozen Fractions costs ~0.1 ms: once per instance.
        return hash(tuple(tuple(sorted(self.types.items())) if f.name == "types" else getattr(self, f.name)
                          for f in fields(self)))

    def __getstate__(self) -> dict:
        # The cached hash covers str hashes, which differ from process to process.
        return {k: v for k, v in self.__dict__.items() if k != "value_hash"}

    def L_safe(self, vtype: VehicleType) -> F:
        """Eq (2): minimum merge gap for a target of length L_v."""
        return 2 * self.S_safe + vtype.length

    def with_overrides(self, overrides: dict[str, float | F]) -> Params:
        """Return a copy with SPEC §4 ``params`` overrides applied (values made exact)."""
        return replace(self, **{k: F(str(v)) if isinstance(v, float) else F(v) for k, v in overrides.items()})


#: Names a scenario's ``params`` may override (SPEC §4).
OVERRIDABLE = ("S_safe", "L_b", "v_min", "v_max", "v_ramp", "step")

DEFAULT = Params()

__all__ = ["CAT", "CAV", "DEFAULT", "KMH", "OVERRIDABLE", "TYPES", "Params", "VehicleType", "fields"]
