"""The case logic of §3.2.2–3.3 — every equation of the paper, written once (trusted core).

One function per strategy.  ``paper`` and ``reference`` differ only where
``x.sound`` is tested; each such place carries a tag ``Ref-N`` and its equation
number and is listed in ``strategies/DEVIATIONS.md``.  The code follows the rules of
``strategies.arith`` so that it runs over floats (SUMO), exact rationals (re-check)
and z3 terms (proofs).

Notation (SPEC §1 and the paper's symbols): x is the front bumper, x = 0 the start
of the acceleration lane; S_p = −x_p is p's distance to it (§3.2.2); the gap from a
follower f to its leader l is x_l − L_l − x_f.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from fractions import Fraction

from .arith import Arith, Bool, Num
from .kinematics import Trajectory
from .params import Params
from .plan import Plan, VehiclePlan
from .shield import room_spacing
from .state import Neighbourhood, Vehicle, ramp_arrival, reaches, t_normal

#: SPEC §2 case ids, in the order reports list them (``gap.accept``: ``strategies.accept``).
CASE_IDS = ("lc.direct", "lc.rear_yields", "lc.front_speeds", "gap.ok", "gap.no_leader", "gap.lead_accel",
            "gap.follow_decel", "gap.both", "adjust.p", "ramp.adjust", "ramp.follow_decel",
            "catcat.ramp_adjust", "cav.ramp_adjust", "gap.accept", "fallback")


class Infeasible(Exception):
    """No feasible plan on this path for this p: a checked condition of ``reference`` failed
    (any controller of ``strategies.interface`` may raise it: its ``decide`` gave up)."""


@dataclass
class Ctx:
    """One evaluation of the case logic: arithmetic, parameters, the name its plans carry,
    whether it is ``reference``'s sound version (``sound``) or the printed one, path so far."""

    ar: Arith
    P: Params
    controller: str
    sound: bool
    path: list[str] = field(default_factory=list)

    def c(self, v: int | Fraction) -> Num:
        return self.ar.num(v)

    def length(self, v: Vehicle) -> Num:
        return self.c(self.P.types[v.vtype].length)

    def accel(self, v: Vehicle) -> Num:
        return self.c(self.P.types[v.vtype].accel)

    @property
    def S(self) -> Num:
        """S_safe of Eq (1) in the formulas; Ref-10: reference plans to S_safe + plan_margin."""
        return self.c(self.P.S_safe + (self.P.plan_margin if self.sound else 0))

    def space(self, f: Vehicle, lead: Vehicle, v: Num) -> Num:
        """The gap a formula plans from follower f to ``lead``, f ending at speed v (or
        below) behind a leader ending no slower.  ``paper``: S_safe of Eq (1).  Ref-14:
        ``reference`` plans Room_ρ for the runtime shield of the braking model
        (``strategies.shield.room_spacing``) plus ``plan_margin`` — the paper's 1.24 m
        cannot be kept by a truck behind a car that brakes (SPEC §7)."""
        if not self.sound:
            return self.S
        return self.c(self.P.plan_margin) + room_spacing(self.ar, self.P, f.vtype, lead.vtype, v)

    @property
    def tie(self) -> Num:
        """Ref-13: the margin by which reference orders final speeds it makes equal."""
        return self.c(self.P.speed_order if self.sound else 0)

    def half(self, v: Num) -> Num:
        return v * self.c(Fraction(1, 2))

    def require(self, cond: Bool, why: str) -> None:
        """``reference`` checks ``cond`` and gives up on this path if it fails; ``paper``
        adds no checks at all."""
        if self.sound and not self.ar.decide(cond, "ref." + why):
            raise Infeasible(why)

    def choose(self, lo: Num, hi: Num, val: Num, eq: str) -> Num:
        """Take ``val`` from [lo, hi] (an empty interval: ``defined`` fails for ``paper``)."""
        if self.sound:
            self.require(self.ar.le(lo, hi), f"interval of Eq {eq} non-empty")
            return val
        return self.ar.pick(lo, hi, val, eq)

    # Trajectories -------------------------------------------------------------------
    def const(self, v: Vehicle) -> Trajectory:
        return Trajectory.constant(self.ar, v.x, v.v)

    def accel_for(self, v: Vehicle, a: Num, t_end: Num) -> Trajectory:
        """Constant acceleration a (negative: deceleration) on [0, t_end], then hold."""
        z = self.c(0)
        return Trajectory(v.x, v.v, ((z, a), (t_end, z)))

    def ramp_profile(self, R: Vehicle, t_n: Num, a: Num, t_r: Num) -> Trajectory:
        """R: original speed to the acceleration lane (t_n), accelerate a until t_merge, hold."""
        z = self.c(0)
        return Trajectory(R.x, R.v, ((z, z), (t_n, a), (t_r, z)))


def planned(v: Vehicle, lane: str, traj: Trajectory, t_change: Num | None = None,
            to: str | None = None) -> VehiclePlan:
    return VehiclePlan(v.id, v.vtype, lane, traj, t_change, to)


def plan_for(x: Ctx, nb: Neighbourhood) -> Plan:
    """The decision of §3.2.2–3.3 for one cooperative vehicle p (SPEC §2 case ids).

    Raises ``Infeasible`` (``reference`` only) with ``x.path`` holding the path so far.
    """
    x.require(reaches(x.ar, nb.R), "R reaches the acceleration lane")  # Ref-15: Eq (19) at v_0 = 0
    if nb.R.vtype == "CAV":
        return ramp_adjust(x, nb, "cav.ramp_adjust")
    if nb.p.vtype == "CAT":
        return ramp_adjust(x, nb, "catcat.ramp_adjust")
    if heavy_flow(x, nb):
        return ramp_adjust(x, nb, "ramp.adjust")
    return lane_change(x, nb)


def heavy_flow(x: Ctx, nb: Neighbourhood) -> bool:
    """§3.2.2 (2) "when the mainline traffic flow is heavy": p−1, p, p+1 within
    ``P.heavy_span`` (the paper gives no threshold; see ``Params.heavy_span``)."""
    if nb.pm1 is None or nb.pp1 is None:
        return False
    return x.ar.decide(x.ar.le(nb.pm1.x - nb.pp1.x, x.c(x.P.heavy_span)), "heavy")


# --------------------------------------------------------------------------------------
# §3.2.2 (1): p changes lanes, helped by q / q+1; then p−1 / p+1 make room for R.


def lane_change(x: Ctx, nb: Neighbourhood) -> Plan:
    """Fig. 2: S_f = x_q − L_q − x_p and S_b = x_p − L_p − x_{q+1} choose 1), 2), "4)" or 4)."""
    ar, S, p, q, qp1 = x.ar, x.S, nb.p, nb.q, nb.qp1
    S_pq = x.space(p, q, p.v) if q is not None else S  # p behind q once in the inner lane
    S_qp = x.space(qp1, p, p.v) if qp1 is not None else S  # q+1 behind p, ending no faster
    f_ok = q is None or ar.decide(ar.le(S_pq, q.x - x.length(q) - p.x), "lc.S_f>=S_safe")
    b_ok = qp1 is None or ar.decide(ar.le(S_qp, p.x - x.length(p) - qp1.x), "lc.S_b>=S_safe")
    if not (f_ok or b_ok):
        return adjust_p(x, nb)
    case = "lc.direct" if f_ok and b_ok else ("lc.rear_yields" if f_ok else "lc.front_speeds")
    x.path.append(case)

    zero = x.c(0)
    S_p = -p.x  # p's distance to the start of the acceleration lane
    x.require(ar.lt(zero, S_p), "p upstream of the acceleration lane")
    x.require(ar.lt(zero, p.v), "p moving")  # Ref-15: Eq (3) at v_p = 0
    t_latest = ar.div(S_p, p.v, "(3)")  # 0 < t <= S_p / v_p, Eq (3) and (5)
    if case == "lc.direct" and not x.sound:
        t_lc = zero  # 1): p "directly changes lanes"
    else:
        # min{a} of Eq (4) / (6) is reached at the latest admissible t.  Ref-1: reference
        # uses it for every lane-change case, so q / q+1 get the most time.
        t_lc = x.choose(zero, t_latest, t_latest, "(3)")

    vehicles = []
    if qp1 is not None:
        traj = x.const(qp1)
        if case == "lc.rear_yields" or x.sound:
            # Eq (4): a_decel^{q+1} >= 2 (v_{q+1} t − v_p t − S_{q+1} + S_p + L_CAV + S_safe) / t².
            d = ar.div(2 * (qp1.v * t_lc - p.v * t_lc + qp1.x + S_p + x.length(p) + S_qp), t_lc * t_lc, "(4)")
            if x.sound:  # Ref-2: q+1 ends no faster than p, and never "decelerates" negatively
                d = ar.max(ar.max(d, ar.div(qp1.v - p.v + x.tie, t_lc, "(4)")), zero)
            traj = x.accel_for(qp1, -d, t_lc)
        vehicles.append(planned(qp1, "inner", traj))
    if q is not None:
        traj = x.const(q)
        if case == "lc.front_speeds" or x.sound:
            if not x.sound and qp1 is not None:
                # (5): t_q <= (S_{q+1} − S_p − S_safe − L_CAV) / (v_{q+1} − v_p) as printed.
                t_b = ar.div(-qp1.x - S_p - S - x.length(p), qp1.v - p.v, "(5)")
                t_lc = ar.pick(zero, ar.min(t_lc, t_b), ar.min(t_lc, t_b), "(5)")
            # Eq (6): a_accel^q >= 2 (S_q + S_safe + L_CAV − S_p + (v_p − v_q) t) / t².
            a = ar.div(2 * (-q.x + S_pq + x.length(q) - S_p + (p.v - q.v) * t_lc), t_lc * t_lc, "(6)")
            if x.sound:  # Ref-3: q ends no slower than p, so p cannot close on it later
                a = ar.max(ar.max(a, ar.div(p.v + x.tie - q.v, t_lc, "(6)")), zero)
            traj = x.accel_for(q, a, t_lc)
        vehicles.append(planned(q, "inner", traj))
    vehicles.append(planned(p, "outer", x.const(p), t_lc, "inner"))
    return merge_gap(x, nb, vehicles)


def merge_gap(x: Ctx, nb: Neighbourhood, vehicles: list[VehiclePlan]) -> Plan:
    """Fig. 5, Eq (7)–(12): after p left, p−1 and p+1 must leave S_safe to R at t_merge.

    R runs at its original speed to x = 0, then at its maximum acceleration until it
    matches v_p (§3.2.1); t_r and x_R(t_merge) from Eq (13), (14), (19).
    """
    ar, R, p, pm1, pp1 = x.ar, nb.R, nb.p, nb.pm1, nb.pp1
    zero = x.c(0)
    t_n, t_r, x_m = ramp_arrival(ar, x.P, R, p.v)
    x.require(ar.lt(zero, t_r), "t_merge > 0")
    lead_short = follow_short = False
    if pm1 is not None:
        S_lead = pm1.x + pm1.v * t_r - x_m - x.length(pm1)  # Eq (8), p−1 at original speed
        S_RL = x.space(R, pm1, p.v)
        lead_short = ar.decide(ar.lt(S_lead, S_RL), "gap.S_p-1|R<S_safe")
    if pp1 is not None:
        S_follow = x_m - (pp1.x + pp1.v * t_r) - x.length(R)  # Eq (11), p+1 at original speed
        S_FR = x.space(pp1, R, p.v)
        follow_short = ar.decide(ar.lt(S_follow, S_FR), "gap.S_R|p+1<S_safe")
    if pm1 is None:
        x.path += ["gap.no_leader"] + (["gap.follow_decel"] if follow_short else [])
    else:
        x.path.append({(True, True): "gap.both", (True, False): "gap.lead_accel",
                       (False, True): "gap.follow_decel", (False, False): "gap.ok"}[lead_short, follow_short])

    if pm1 is not None:
        a = zero
        if lead_short:
            dS = S_RL - S_lead  # Eq (7)
            # Eq (9) prints a = ΔS / t_r, which is m/s, not an acceleration.  Ref-4: to move
            # ΔS further within t_r at constant acceleration takes a = 2 ΔS / t_r².
            a = ar.div(2 * dS, t_r * t_r, "(9)") if x.sound else ar.div(dS, t_r, "(9)")
        if x.sound:  # Ref-5: p−1 ends no slower than R, so R cannot close on it after t_merge
            a = ar.max(a, ar.div(p.v + x.tie - pm1.v, t_r, "(9)"))
        vehicles.append(planned(pm1, "outer", x.accel_for(pm1, a, t_r)))
    if pp1 is not None:
        d = zero
        if follow_short:
            dS = S_FR - S_follow  # Eq (10); Eq (12) as printed: a = ΔS / t_r (Ref-4)
            d = ar.div(2 * dS, t_r * t_r, "(12)") if x.sound else ar.div(dS, t_r, "(12)")
        if x.sound:  # Ref-5: p+1 ends no faster than R
            d = ar.max(d, ar.div(pp1.v - p.v + x.tie, t_r, "(12)"))
        vehicles.append(planned(pp1, "outer", x.accel_for(pp1, -d, t_r)))
    vehicles.append(planned(R, "ramp", x.ramp_profile(R, t_n, x.accel(R), t_r), t_r, "outer"))
    return finish(x, nb, vehicles, t_r, x_m, p.v, outer=(pm1, p, R, pp1), inner=(nb.q, p, nb.qp1))


# --------------------------------------------------------------------------------------
# §3.2.2 (1) last case 4): S_b < S_safe and S_f < S_safe — p itself adjusts, Eq (13)–(23).


def adjust_p(x: Ctx, nb: Neighbourhood) -> Plan:
    """R merges between p and p+1: R's acceleration time from Eq (22), p's acceleration
    from Eq (23); R accelerates at its predetermined (maximum) acceleration."""
    x.path.append("adjust.p")
    ar, R, p, pp1 = x.ar, nb.R, nb.p, nb.pp1
    zero = x.c(0)
    a_R = x.accel(R)
    v0 = R.v
    x_s = ar.max(R.x, zero)  # where R starts accelerating (0 while R is on the ramp)
    t_n = t_normal(ar, R)
    # Eq (16): (v_min − v0)/a <= t_accel <= (sqrt(v0² + 2 a L_b) − v0)/a.
    lo = ar.div(x.c(x.P.v_min) - v0, a_R, "(16)")
    hi = ar.div(ar.sqrt(v0 * v0 + 2 * a_R * (x.c(x.P.L_b) - x_s), "(16)") - v0, a_R, "(16)")
    if pp1 is not None:
        # Eq (22): R stays S_safe ahead of p+1 (at its original speed) at t_merge.
        dv = v0 - pp1.v
        # p+1 only slows down (Ref-6), so its speed now bounds the one it ends at.
        rad = dv * dv + 2 * a_R * (pp1.x + x.length(R) + x.space(pp1, R, pp1.v) + pp1.v * t_n - x_s)
        # Ref-9: a negative radicand means the gap to p+1 holds for every t (no bound).
        if not x.sound or ar.decide(ar.le(zero, rad), "adjust.rad22>=0"):
            lo = ar.max(lo, ar.div(ar.sqrt(rad, "(22)") - dv, a_R, "(22)"))
    if x.sound:
        lo = ar.max(lo, zero)
    t_acc = x.choose(lo, hi, lo, "(16)")
    v_merge = v0 + a_R * t_acc  # Eq (13)
    x_m = x_s + v0 * t_acc + x.half(a_R * t_acc * t_acc)  # Eq (14)
    t_r = t_n + t_acc  # Eq (19)
    x.require(ar.lt(zero, t_r), "t_merge > 0")
    # Eq (23): a_p >= 2 (x_R(t_merge) + S_safe + L_CAV − x_p − v_p t_r) / t_r²; take the minimum.
    a_p = ar.div(2 * (x_m + x.space(R, p, v_merge) + x.length(p) - p.x - p.v * t_r), t_r * t_r, "(23)")
    if x.sound:  # Ref-6: with Eq (17), p ends no slower than R
        a_p = ar.max(a_p, ar.div(v_merge + x.tie - p.v, t_r, "(17)"))
    vehicles = [planned(p, "outer", x.accel_for(p, a_p, t_r))]
    if pp1 is not None:
        traj = x.const(pp1)
        if x.sound:  # Ref-6: p+1 ends no faster than R
            traj = x.accel_for(pp1, -ar.max(ar.div(pp1.v - v_merge + x.tie, t_r, "(20)"), zero), t_r)
        vehicles.append(planned(pp1, "outer", traj))
    if nb.pm1 is not None and x.sound:
        vehicles.append(planned(nb.pm1, "outer", x.const(nb.pm1)))  # Ref-7: p must not reach p−1
    vehicles.append(planned(R, "ramp", x.ramp_profile(R, t_n, a_R, t_r), t_r, "outer"))
    return finish(x, nb, vehicles, t_r, x_m, v_merge, outer=(nb.pm1, p, R, pp1), inner=())


# --------------------------------------------------------------------------------------
# §3.2.2 (2) and §3.3: R adjusts its acceleration, p keeps v_p; p+1 may decelerate.


def ramp_adjust(x: Ctx, nb: Neighbourhood, case: str) -> Plan:
    """Eq (24)–(30) (``ramp.adjust``); with L_p = L_CAT it is Eq (31)–(32)
    (``catcat.ramp_adjust``); for a CAV R (``cav.ramp_adjust``) L_R = L_CAV."""
    x.path.append(case)
    ar, R, p, pp1 = x.ar, nb.R, nb.p, nb.pp1
    zero = x.c(0)
    v0 = R.v
    x_s = ar.max(R.x, zero)
    t_n = t_normal(ar, R)
    v_R = p.v - x.tie  # Ref-13: R ends a margin slower than the p it follows (paper: v_p)
    # Eq (27)/(32): a' <= (v_p − v0)² / (2 (S_safe + L_p − x_p − v_p |x_R|/v0)).
    D = x.space(R, p, v_R) + x.length(p) + x_s - p.x - p.v * t_n
    if x.sound:
        # Ref-8: R must really accelerate (v_p > v0) for Eq (24)–(25) to describe it; for
        # D <= 0 every a' keeps the gap to p (the printed bound is then negative or
        # undefined); a' never exceeds R's maximum acceleration.
        x.require(ar.lt(v0, v_R), "v_p > v0")
        a_max = x.accel(R)
        if ar.decide(ar.lt(zero, D), "ramp.D>0"):
            a_adj = ar.min(ar.div((v_R - v0) * (v_R - v0), 2 * D, "(27)"), a_max)
        else:
            a_adj = a_max
    else:
        a_adj = ar.div((p.v - v0) * (p.v - v0), 2 * D, "(27)")  # the largest a' allowed
    x_m = x_s + ar.div(v_R * v_R - v0 * v0, 2 * a_adj, "(24)")
    t_r = t_n + ar.div(v_R - v0, a_adj, "(25)")
    vehicles = [planned(p, "outer", x.const(p))]
    if pp1 is not None:
        S_follow = x_m - (pp1.x + pp1.v * t_r) - x.length(R)  # Eq (29) at original speed
        d = zero
        S_FR = x.space(pp1, R, v_R)
        if ar.decide(ar.lt(S_follow, S_FR), "ramp.S_R|p+1<S_safe"):
            x.path.append("ramp.follow_decel")
            # Eq (30): a_decel^{p+1} >= 2 (S_safe + L_R + x_{p+1} + v_{p+1} t_r − x_R(t_merge)) / t_r².
            d = ar.div(2 * (S_FR + x.length(R) + pp1.x + pp1.v * t_r - x_m), t_r * t_r, "(30)")
        if x.sound:  # Ref-5: p+1 ends no faster than R
            d = ar.max(d, ar.div(pp1.v - v_R + x.tie, t_r, "(30)"))
        vehicles.append(planned(pp1, "outer", x.accel_for(pp1, -d, t_r)))
    if nb.pm1 is not None and x.sound:
        vehicles.append(planned(nb.pm1, "outer", x.const(nb.pm1)))  # Ref-7: p must not reach p−1
    vehicles.append(planned(R, "ramp", x.ramp_profile(R, t_n, a_adj, t_r), t_r, "outer"))
    return finish(x, nb, vehicles, t_r, x_m, v_R, outer=(nb.pm1, p, R, pp1), inner=())


# --------------------------------------------------------------------------------------


def finish(x: Ctx, nb: Neighbourhood, vehicles: list[VehiclePlan], t_r: Num, x_m: Num, v_merge: Num,
           outer: tuple, inner: tuple) -> Plan:
    """Assemble the plan; lane orders are front to back."""
    ids = {v.id for v in vehicles}
    order = {
        "ramp": (nb.R.id,),
        "outer": tuple(v.id for v in outer if v is not None and v.id in ids),
        "inner": tuple(v.id for v in inner if v is not None and v.id in ids),
    }
    return Plan(x.controller, tuple(x.path), True, tuple(vehicles), t_r, x_m,
                {k: v for k, v in order.items() if v}, coop=nb.p.id, v_merge=v_merge)
