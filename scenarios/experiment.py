"""One run of the paper's experiment (§4): a flow combination under one strategy in SUMO.

``none``: every vehicle is IDM + LC2013 (Table 1 vTypes of ``scenarios.replay``).

``preemptive``: the ``reference`` controller manages every ramp vehicle.  Choices (the
paper fixes none of them; every mechanism is counted in ``ControlStats``):

* Decision point ``CONTROL_X`` = −300 m on the ramp.  Front to back, every ramp vehicle
  past it that is in no plan is R and is handed to the controller (every
  ``REPLAN_PERIOD`` s until a plan is adopted) with every mainline vehicle at
  x ≤ ``MAIN_ZONE_HI``.  FIFO: a ramp vehicle behind an unplanned one is not asked (its
  plan would ignore the one ahead); it waits (``waited_behind``).
* The candidates p are tried in the §3.2.1 order exactly as ``strategies.controllers.plan``
  does (``try_candidate`` is its ``decide`` over floats, also naming the first failing
  check: ``fail_reasons`` counts it for the §3.2.1 p of every decision that ends in
  fallback).  A feasible plan is adopted only if
  - it names no other plan's ramp vehicle (``rejected_locked``);
  - every running plan keeps its guarantees (``compatible``): each of its vehicles keeps
    S_safe + margin/2 to each vehicle of the new plan in every shared lane up to the
    earlier release, closed form (``strategies.kinematics.gaps_hold``) — mainline
    vehicles of a running plan may be taken over by the new one (``takeovers``) only
    under this check (``rejected_cross`` otherwise);
  - the safety net would not abort it at once (``rejected_guard``);
  - R could still stop before the lane end if blocked at x_merge (``rejected_late``), no
    mainline vehicle is slowed below v_min (``rejected_slow``), and it ends within
    ``MAX_PLAN_TIME`` (``rejected_long``).
  At most ``MAX_CANDIDATES`` candidates are tried per decision (``candidate_cap``).
  Adopted plans running beside others are ``chained``.
* A plan is followed exactly by its vehicles (speed mode 32, lane-change mode 0,
  ``setSpeed`` each step from per-step samples, lane changes at the planned instants with
  the replay's ``moveTo`` fix) until ``RELEASE_AFTER`` s after its last breakpoint / lane
  change, and at least to t_merge + min(plan_hold, ``HOLD_CAP``); then its vehicles return to
  IDM + LC2013, with a relaxed IDM headway when they
  are closer than IDM's desired gap (``_relax``, ``relaxed``).
* Safety nets against traffic no plan controls: ``_guard`` (a planned vehicle that could
  no longer stop behind an unplanned leader: before R has merged the plan is aborted
  and R planned afresh at once, ``aborts_guard``; afterwards only that vehicle leaves it,
  ``partial_aborts``) and ``_blocked`` (a planned lane change into a lane where an
  unplanned vehicle is too close: R's merge is retried step by step while R can still
  stop before the lane end, ``deferred_merges``, otherwise the plan is aborted,
  ``aborts_lane``).
* Fallback in traffic (no adoptable plan): R drives on under IDM (default speed mode);
  on the acceleration lane it lines up with the longest nearby outer-lane gap without
  ever going faster than lets it stop before the lane end, and merges as soon as the
  gap beside it is already safe for the actual SUMO states (``_gap_accept``: S_safe plus
  braking distances, ``gap_accepts``).  It never stops dead for good and never forces
  its way in; it is asked for a plan again every second.

Measurements (warm-up excluded: only vehicles scheduled to depart at t ≥ warm-up are
measured; per-step quantities only in [warm-up, warm-up + duration)):

* delay, Eq (33)–(34): t_act = time from crossing ``x_in`` to crossing ``X_OUT`` (front
  bumper, interpolated within the step); t_min = Σ segment length / v_free, v_free the
  speed limit of the segment (mainline: L = 1550 m at 100 km/h; ramp: 350 m at 60 km/h,
  then 650 m at 100 km/h).  Beside it SUMO's tripinfo ``timeLoss``.
* average speed, Eq (35): mean of the instantaneous speeds of all vehicle observations
  (one per vehicle per step) inside the measured section, mainline and ramp vehicles
  separately; also per 30 s bin for Fig. 13.
* fuel: Σ ``getFuelConsumption`` (mg/s) × step over all vehicles in the network.
* emergency braking: a speed drop in one step beyond the type's decel (Table 1) × step.
* collisions: SUMO's (contact only, ``--collision.mingap-factor 0``), once per pair.
"""

from __future__ import annotations

import math
import shutil
import tempfile
import time
import xml.etree.ElementTree as ET
from bisect import bisect_right
from collections import Counter
from dataclasses import asdict, dataclass, field
from pathlib import Path
from types import SimpleNamespace
from typing import Any

from scenarios.network import Geometry, build_network, geometry
from scenarios.replay import (
    LC_MODE_DEFAULT,
    LC_MODE_PLAN,
    SPEED_MODE_DEFAULT,
    SPEED_MODE_PLAN,
    sumo_options,
)
from scenarios.replay_tracks import Track, complete_lane_change, tracks
from scenarios.traffic import Demand, demand_xml, departures
from strategies.arith import FLOAT, Undefined
from strategies.cases import Ctx, Infeasible, plan_for
from strategies.kinematics import Trajectory, gaps_hold
from strategies.params import DEFAULT, Params
from strategies.plan import LANES, Plan
from strategies.safety import conditions, recoverable
from strategies.state import MergeState, Vehicle, candidates, neighbourhood

STRATEGIES = ("none", "preemptive")
CONTROL_X = -300.0  # m on the ramp: where R is handed to the controller
MAIN_ZONE_HI = 300.0  # m: mainline vehicles up to here are in the controller's state
MAIN_IN, RAMP_IN, X_OUT = -900.0, -350.0, 650.0  # measured section (front bumper)
RELEASE_AFTER = 1.0  # s after a plan's last breakpoint / lane change
# Plans hold their vehicles until t_merge + min(Params.plan_hold, HOLD_CAP).  Releasing
# before plan_hold keeps the controller's guarantees: after t_merge every planned speed
# is constant, so the gaps checked up to plan_hold hold before it and a pair that is
# recoverable then (Ref-11) is recoverable earlier (same speeds, a larger gap).  Holding
# the full 30 s in traffic keeps slowed vehicles slow long enough to block the next plans.
HOLD_CAP = 10.0
HOLD_MAX = 20.0  # s: a running plan is held at most this long beyond its own release
MAX_PLAN_TIME = 60.0  # s: plans whose last breakpoint / lane change comes later are not adopted
REPLAN_PERIOD = 1.0
# The roadside unit's compute budget per decision: the first MAX_CANDIDATES candidates of
# the §3.2.1 order (``strategies.controllers.plan`` tries all; ``candidate_rank`` shows
# which ranks the adopted plans had, ``candidate_cap`` how often the budget ended a search).
MAX_CANDIDATES = 6
STUCK_RELEASE = math.inf  # s at rest before a waiting R is handed to LC2013 (never: gap acceptance)
RELAX_RATE = 0.05  # s of IDM headway (and 0.1 m of minGap) regained per s after a plan ends
GUARD_REACTION = 0.3  # s: the safety net's reaction time for a planned follower
ADOPT_HEADROOM = 0.5  # s: extra reaction time the safety net must allow when a plan is adopted
GAP_REACTION = 0.5  # s: reaction time assumed by gap acceptance (both neighbours)
WAIT_DECEL = 0.5  # × Table 1 decel: a waiting R can always stop at this rate before the lane end
WAIT_STOP = 5.0  # m before L_b where a waiting R would come to rest
SEEK_RANGE, SEEK_GAIN = 60.0, 0.4  # a waiting R lines up with the longest gap within 60 m
LC_CLEAR = 80.0  # m: LC2013 may merge a waiting R only with no planned vehicle this close
# Letting LC2013 merge a waiting R as well (beside gap acceptance) was measured worse at
# 1400/500 and 1800/600 (600 s, seed 0: mainline delay 8.8 → 59 s and 18.5 → 77 s): off.
WAIT_LC2013 = False
DRAIN = 120.0  # s at most simulated after the last departure so measured vehicles finish
SPEED_BIN = 30.0  # s, Fig. 13
TRACE_EVERY = 5  # steps between trajectory samples (Fig. 9–12)
TRACE_SPAN = 300.0  # s of trajectories recorded after warm-up

_SPEED, _LANE, _POS, _FUEL = 0x40, 0x51, 0x56, 0x65
_SUBSCRIBED = (_LANE, _POS, _SPEED, _FUEL)


@dataclass(frozen=True)
class RunSpec:
    mainline: int
    ramp: int
    strategy: str
    seed: int
    warmup: float
    duration: float
    truck_share: float = 0.2
    trace: bool = False  # record outer-lane and ramp trajectories (figures)


# --- metrics (pure) ----------------------------------------------------------------------


def free_flow_time(segments: list[tuple[float, float]]) -> float:
    """Eq (34) over a section of segments (length L_k, free speed v_k): Σ L_k / v_k."""
    return sum(length / v for length, v in segments)


def section(origin: str, P: Params = DEFAULT) -> tuple[float, list[tuple[float, float]]]:
    """x_in of the measured section and its (length, v_free) segments, for mainline or ramp."""
    vmax, vramp = float(P.v_max), float(P.v_ramp)
    if origin == "main":
        return MAIN_IN, [(X_OUT - MAIN_IN, vmax)]
    return RAMP_IN, [(0.0 - RAMP_IN, vramp), (X_OUT, vmax)]


def mean_delay(t_act: list[float], t_min: float) -> float:
    """Eq (33): (1/n) Σ (t_i^act − t_i^min); NaN for no vehicle."""
    return sum(t - t_min for t in t_act) / len(t_act) if t_act else math.nan


def mean_speed(speeds: list[float]) -> float:
    """Eq (35): (1/n) Σ v_i over the n observed vehicles; NaN for none."""
    return sum(speeds) / len(speeds) if speeds else math.nan


def crossing(t: float, dt: float, x_prev: float, x_now: float, x_line: float) -> float | None:
    """The instant the front bumper crossed ``x_line`` during the step ending at t (linear)."""
    if x_prev < x_line <= x_now:
        return t - dt + dt * (x_line - x_prev) / (x_now - x_prev)
    return None


# --- controller bookkeeping -------------------------------------------------------------


@dataclass
class _Active:
    """An adopted plan while its vehicles follow it."""

    target: str
    plan: Plan
    ids: set[str]  # vehicles it still controls (another plan may take one over, see ``_ask``)
    t_dec: float
    release_at: float
    release0: float  # as adopted; holds extend ``release_at`` by at most HOLD_MAX


@dataclass
class ControlStats:
    decisions: int = 0  # times a ramp vehicle was handed to ``reference``
    adopted: int = 0  # plans adopted (each merges one ramp vehicle)
    chained: int = 0  # of those, adopted while another plan was running (cross-checked)
    fallback: int = 0  # decisions with no adoptable plan: R waits (IDM + gap acceptance)
    no_candidate: int = 0  # no mainline vehicle at all in the control zone
    undefined: int = 0  # a formula undefined at this state (counted per candidate)
    rejected_locked: int = 0  # feasible plans skipped: they name the R of a running plan
    takeovers: int = 0  # mainline vehicles handed from a running plan to a new one (re-checked)
    held: int = 0  # running plans held longer because a new plan shares a lane with them
    rejected_cross: int = 0  # feasible plans skipped: they conflict with a running plan
    rejected_guard: int = 0  # feasible plans skipped: the safety net would abort them at once
    rejected_slow: int = 0  # feasible plans skipped: a mainline vehicle would end below v_min
    rejected_long: int = 0  # feasible plans skipped: last breakpoint beyond MAX_PLAN_TIME
    rejected_late: int = 0  # feasible plans skipped: R could not stop before L_b if blocked at x_merge
    waited_behind: int = 0  # ramp vehicles put in fallback unasked: an unplanned one was ahead (FIFO)
    relaxed: int = 0  # released vehicles whose IDM headway was relaxed (post-merge gaps)
    gap_accepts: int = 0  # fallback merges into a gap that is already safe
    forced_releases: int = 0  # waiting R at rest for STUCK_RELEASE s, released to LC2013
    aborts: int = 0  # plans given up by the safety net (guard + blocked lane change)
    aborts_guard: int = 0
    partial_aborts: int = 0  # planned vehicles the safety net took out of a plan that went on
    aborts_lane: int = 0
    deferred_merges: int = 0  # R's planned merge blocked by unplanned traffic, retried later
    lane_failures: int = 0
    merged_plan: int = 0  # ramp vehicles that entered the outer lane by a plan
    merged_gap: int = 0  # … by gap acceptance
    merged_free: int = 0  # … by LC2013 after a forced release
    merged_lc2013: int = 0  # … by LC2013 while waiting (no planned vehicle beside it)
    ramp_vehicles_fallback: int = 0  # ramp vehicles that had at least one fallback
    max_divergence_m: float = 0.0
    candidate_cap: int = 0  # decisions that stopped at MAX_CANDIDATES candidates
    candidate_rank: Counter[str] = field(default_factory=Counter)  # §3.2.1 rank of the adopted p
    paths: Counter[str] = field(default_factory=Counter)  # case paths of the adopted plans
    fail_reasons: Counter[str] = field(default_factory=Counter)  # first failing check, §3.2.1 p
    failures: list[dict[str, Any]] = field(default_factory=list)


def try_candidate(P: Params, nb: Any) -> tuple[Plan | None, str]:
    """``strategies.controllers.decide`` for one candidate p over floats, also naming the
    first checked condition that fails (vehicle ids replaced by their roles)."""
    x = Ctx(FLOAT, P, "reference")
    try:
        p = plan_for(x, nb)
        if p.merge_time is not None:
            # The two cheapest conditions of ``strategies.safety.conditions`` first (same
            # formulas over floats): most candidates fail one of them, and the full list
            # (closed-form gaps for every pair) costs ~1 ms.
            vm, xm = float(p.v_merge), float(p.merge_x)  # type: ignore[arg-type]
            if not (float(P.v_min) <= vm <= float(P.v_max)):
                return None, "/".join(x.path) + ": speed.merge"
            if not (0.0 <= xm and xm + vm * float(P.step) <= float(P.L_b)):
                return None, "/".join(x.path) + ": lane.end"
        for name, cond in conditions(FLOAT, P, p):
            if not cond:
                return None, "/".join(x.path) + ": " + _roles(name, nb)
        return p, "/".join(x.path)
    except Infeasible as e:
        return None, "/".join(x.path) + ": " + str(e)
    except Undefined as e:
        return None, "/".join(x.path) + ": undefined " + str(e)


def _roles(name: str, nb: Any) -> str:
    roles = {}
    for role in ("R", "p", "pm1", "pp1", "q", "qp1"):
        v = getattr(nb, role)
        if v is not None:
            roles[v.id] = {"pm1": "p-1", "pp1": "p+1", "qp1": "q+1"}.get(role, role)
    head, _, tail = name.partition(":")
    if not tail:
        return name
    parts = tail.replace("->", ":").split(":")
    if head == "gap":
        return f"gap:{parts[0]}:{roles.get(parts[1], '?')}->{roles.get(parts[2], '?')}"
    return f"{head}:{roles.get(parts[0], '?')}"


def rebase(tr: Trajectory, tau: float) -> Trajectory:
    """The trajectory ``tr`` seen from its time ``tau`` on (time 0 = ``tau``), floats
    (the states carried across breakpoints as in ``Trajectory.pieces``)."""
    segs = [(float(t0), float(a)) for t0, a in tr.segments]
    x, v = float(tr.x0), float(tr.v0)
    i = 0
    while i + 1 < len(segs) and segs[i + 1][0] <= tau:
        d = segs[i + 1][0] - segs[i][0]
        x, v = x + v * d + 0.5 * segs[i][1] * d * d, v + segs[i][1] * d
        i += 1
    d = tau - segs[i][0]
    a = segs[i][1]
    return Trajectory(x + v * d + 0.5 * a * d * d, v + a * d,
                      ((0.0, a), *((t0 - tau, b) for t0, b in segs[i + 1:])))


_Occ = list[tuple[str, Trajectory, float, float | None]]


def _occupancies(plan: Plan, tau: float, step: float, ids: set[str] | None = None) -> dict[str, _Occ]:
    """Per lane: (vehicle, trajectory from ``tau`` on, enter, leave) as in
    ``strategies.safety.occupancy`` (the lane left is held one step longer); only the
    vehicles in ``ids`` if given."""
    out: dict[str, _Occ] = {}
    for vp in plan.vehicles:
        if ids is not None and vp.id not in ids:
            continue
        tr = rebase(vp.traj, tau)
        if vp.lane_change is None or vp.to_lane is None:
            out.setdefault(vp.lane, []).append((vp.id, tr, 0.0, None))
            continue
        lc = float(vp.lane_change) - tau
        if lc + step > 0.0:
            out.setdefault(vp.lane, []).append((vp.id, tr, 0.0, lc + step))
        out.setdefault(vp.to_lane, []).append((vp.id, tr, max(lc, 0.0), None))
    return out


_OCC_CACHE: dict[Any, dict[str, _Occ]] = {}  # cleared at every decision (``Preemptive._ask``)


def compatible(new: Plan, old: Plan, tau_old: float, horizon: float, P: Params,
               old_ids: set[str] | None = None, tau_new: float = 0.0,
               new_ids: set[str] | None = None) -> bool:
    """Every same-lane pair of one vehicle of ``new`` (decided ``tau_new`` s ago, default
    now) and one of ``old`` (decided ``tau_old`` s ago) keeps S_safe + margin/2 (the check
    of ``strategies.safety``) on [0, horizon] (s from now), closed form (``gaps_hold``);
    the leader is the vehicle ahead when both first share the lane.  At the horizon (the
    earlier release, when both still share the lane) the pair must also be one the
    follower's own driving can take over: ``handover_ok``.  Only the vehicles in
    ``old_ids`` / ``new_ids`` if given (those the plans still control)."""
    step = float(P.step)
    s = FLOAT.num(P.S_safe + P.plan_margin / 2)
    a = _occupancies(new, tau_new, step, new_ids)
    key = (id(old), round(tau_old, 6), None if old_ids is None else frozenset(old_ids))
    b = _OCC_CACHE.get(key)
    if b is None:
        b = _OCC_CACHE[key] = _occupancies(old, tau_old, step, old_ids)
    for lane, rows in a.items():
        for vid, tv, a0, a1 in rows:
            for wid, tw, b0, b1 in b.get(lane, ()):
                lo = max(a0, b0)
                hi = min(x for x in (a1, b1, horizon) if x is not None)
                if hi <= lo:
                    continue
                xv, xw = tv.position(FLOAT, lo), tw.position(FLOAT, lo)
                lead, follow, lid = (tv, tw, vid) if xv >= xw else (tw, tv, wid)
                vt = (new if lid == vid else old).vehicle(lid).vtype
                if not gaps_hold(FLOAT, lead, follow, float(P.types[vt].length), lo, hi, s):
                    return False
                if hi == horizon:
                    ft = (old if lid == vid else new).vehicle(wid if lid == vid else vid).vtype
                    g = lead.position(FLOAT, hi) - float(P.types[vt].length) - follow.position(FLOAT, hi)
                    if not handover_ok(P, g, follow.speed(FLOAT, hi), lead.speed(FLOAT, hi), ft, vt):
                        return False
    return True


def handover_ok(P: Params, gap: float, v_f: float, v_l: float, t_f: str, t_l: str) -> bool:
    """A pair IDM can take over: a follower closing in on its leader can still match the
    leader's speed braking at its Table 1 deceleration and stay S_safe behind,
    (v_f − v_l)² ≤ 2 b_f (gap − S_safe) (``strategies.safety.recoverable``), here for
    pairs of two plans."""
    return recoverable(FLOAT, P, gap, v_f - v_l, float(P.types[t_f].decel))


def _last(p: Plan, P: Params | None = None) -> float:
    """A plan's last breakpoint or lane change (s after its decision), or, when the
    controller's parameters fix how long a plan holds its vehicles after the merge
    (``Params.plan_hold``: its gaps are checked up to then), t_merge + plan_hold."""
    last = max([float(s) for vp in p.vehicles for s, _ in vp.traj.segments]
               + [float(vp.lane_change) for vp in p.vehicles if vp.lane_change is not None] + [0.0])
    hold = getattr(P, "plan_hold", None)
    if hold is not None and p.merge_time is not None:
        return max(last, float(p.merge_time) + min(float(hold), HOLD_CAP) - RELEASE_AFTER)
    return last


class Preemptive:
    """The ``preemptive`` strategy inside one running simulation (module docstring)."""

    def __init__(
        self, P: Params, geo: Geometry, vtypes: dict[str, str], lane_map: dict[str, tuple[int, float]]
    ) -> None:
        self.P, self.geo, self.vtypes, self.lane_map = P, geo, vtypes, lane_map
        self.v_max = float(P.v_max)
        self.dt = float(P.step)
        self.S = float(P.S_safe)
        self.length = {k: float(v.length) for k, v in P.types.items()}
        self.decel = {k: float(v.decel) for k, v in P.types.items()}
        self.tau = float(P.idm_tau)
        self.tracks: dict[str, Track] = {}
        self.owner: dict[str, _Active] = {}
        self.active: list[_Active] = []
        self.next_ask: dict[str, float] = {}
        self.still_since: dict[str, float] = {}
        self.waiting: set[str] = set()  # ramp vehicles in fallback: IDM + gap acceptance
        self.had_fallback: set[str] = set()
        self.free: set[str] = set()  # ramp vehicles released to LC2013
        self.merging: dict[str, str] = {}  # ramp vehicle -> how it is entering the outer lane
        self.relax_new: set[str] = set()
        self.deferred: set[str] = set()
        self.relax: dict[str, tuple[float, float, float]] = {}  # vid -> (t0, tau0, minGap0)
        self.min_gap = float(P.idm_min_gap)
        self.stats = ControlStats()
        self._m = SimpleNamespace(lane_map=lane_map)

    # -- bookkeeping --------------------------------------------------------------------

    def classify(self, a: str, b: str) -> dict[str, Any]:
        """Who was under control when ``a`` and ``b`` touched: ``same_plan`` (the plan
        itself is unsafe), ``two_plans``, ``plan_vs_free`` (one planned, one not),
        ``waiting`` (a ramp vehicle in fallback or just merged by gap acceptance), ``free``."""
        oa, ob = self.owner.get(a), self.owner.get(b)
        ga = a in self.waiting or self.merging.get(a) == "gap"
        gb = b in self.waiting or self.merging.get(b) == "gap"
        if oa is not None and oa is ob:
            kind = "same_plan"
        elif oa is not None and ob is not None:
            kind = "two_plans"
        elif oa is not None or ob is not None:
            kind = "plan_vs_free"
        elif ga or gb:
            kind = "waiting"
        else:
            kind = "free"
        plans = [None if o is None else {"R": o.target, "t_dec": round(o.t_dec, 1)} for o in (oa, ob)]
        return {"kind": kind, "collider_plan": plans[0], "victim_plan": plans[1]}

    def departed(self, veh_api: Any, vid: str) -> None:
        if vid.startswith("r"):
            veh_api.setLaneChangeMode(vid, LC_MODE_PLAN)

    # -- every step -----------------------------------------------------------------------

    def before_step(self, veh_api: Any, k: int, res: dict[str, dict[int, Any]]) -> None:
        """Command the planned speed of step ``k`` and the planned lane changes due."""
        aborted: dict[int, _Active] = {}
        t = k * self.dt
        for vid, tr in self.tracks.items():
            if vid not in res:
                continue
            i = min(k - tr.k0, len(tr.pv) - 1)
            v_next = tr.pv[i]
            if v_next != tr.last_cmd:
                veh_api.setSpeed(vid, v_next)
                tr.last_cmd = v_next
            if tr.lane_change is not None and not tr.requested and k >= tr.k_switch:
                act = self.owner[vid]
                if self._blocked(vid, tr.to_lane or tr.lane, res):
                    if vid == act.target and self._defer(act, vid, k, res):
                        continue
                    aborted[id(act)] = act
                    continue
                r = res[vid]
                lane_id, _ = self.geo.to_sumo(tr.to_lane or tr.lane, r[_POS] + self.lane_map[r[_LANE]][1])
                veh_api.changeLane(vid, int(lane_id.rpartition("_")[2]), 0.0)
                tr.requested = True
        for act in aborted.values():
            self._release(veh_api, act, res, t)
            self.stats.aborts += 1
            self.stats.aborts_lane += 1
        for vid in self.merging:
            if self.merging[vid] == "gap?" and vid in res:  # gap acceptance decided last step
                veh_api.changeLane(vid, 1, 0.0)

    def _keeps_speed(self, pl: Plan, R: str) -> bool:
        """No planned mainline vehicle is slowed below min(v_min, its speed now): v_min is
        the paper's minimum speed of the outer lane (§3.2.2), and a plan holds its vehicles
        at their final speeds until it ends (an Eq (30) p+1 braking almost to a stop would
        block the mainline for the whole hold)."""
        v_min = float(self.P.v_min)
        for vp in pl.vehicles:
            if vp.id == R:
                continue
            floor = min(v_min, float(vp.traj.v0)) - 1e-9
            if any(float(pc.v) < floor for pc in vp.traj.pieces(FLOAT)):
                return False
        return True

    def _chain(self, pl: Plan, t: float, release: float, shared: set[str]) -> list[_Active] | None:
        """Can ``pl`` (released at ``release``) run beside the running plans?  Invariant:
        every two running plans are ``compatible`` up to the earlier of their releases.
        A running plan A that is compatible with ``pl`` only if it is held (its vehicles
        keep their final planned speeds) until ``release`` is held, after re-checking A
        against every other running plan up to the new earlier release.  Returns the
        plans to hold, or None if ``pl`` conflicts."""
        P = self.P
        hold: list[_Active] = []
        for a in self.active:
            ids = a.ids - shared
            if compatible(pl, a.plan, t - a.t_dec, min(a.release_at, release) - t, P, ids):
                continue
            if a.release_at < release <= a.release0 + HOLD_MAX and \
                    compatible(pl, a.plan, t - a.t_dec, release - t, P, ids):
                hold.append(a)
                continue
            return None
        if not hold:
            return hold
        new_rel = {id(a): max(a.release_at, release) if a in hold else a.release_at for a in self.active}
        for i, a in enumerate(self.active):
            for b in self.active[i + 1:]:
                if a not in hold and b not in hold:
                    continue
                h_old = min(a.release_at, b.release_at)
                h_new = min(new_rel[id(a)], new_rel[id(b)])
                if h_new > h_old and not compatible(a.plan, b.plan, t - b.t_dec, h_new - t, P,
                                                    b.ids - shared, t - a.t_dec, a.ids - shared):
                    return None
        return hold

    def _hold(self, act: _Active, until: float) -> None:
        """Keep ``act``'s vehicles on their plan (final planned speeds) until ``until``."""
        if act.release_at >= until:
            return
        act.release_at = until
        self.stats.held += 1
        k_end = math.ceil(until / self.dt) + 2
        for vid in act.ids:
            tr = self.tracks.get(vid)
            if tr is not None and tr.k0 + len(tr.pv) <= k_end:
                tr.sample(tr.k0, k_end + 20, self.dt)

    def _defer(self, act: _Active, R: str, k: int, res: dict[str, dict[int, Any]]) -> bool:
        """R's merge is blocked by traffic outside the plan: R goes on along its planned
        trajectory on the acceleration lane (the plan's gaps to its planned vehicles hold
        for every later merge instant too) and tries again next step, as long as it can
        still stop at its Table 1 deceleration ``WAIT_STOP`` m before the lane end."""
        r = res[R]
        x, v = r[_POS] + self.lane_map[r[_LANE]][1], r[_SPEED]
        L_b, dt = float(self.P.L_b), self.dt
        if x + 2 * v * dt + v * v / (2 * self.decel[self.vtypes[R]]) >= L_b - WAIT_STOP:
            return False
        t = k * dt
        until = t + RELEASE_AFTER
        if act.release_at < until:
            # Held longer: the other running plans must stay compatible up to then.
            for b in self.active:
                if b is not act and min(act.release_at, b.release_at) < min(until, b.release_at) and \
                        not compatible(act.plan, b.plan, t - b.t_dec, min(until, b.release_at) - t, self.P,
                                       b.ids, t - act.t_dec, act.ids):
                    return False
        if R not in self.deferred:
            self.deferred.add(R)
            self.stats.deferred_merges += 1
        self._hold(act, until)
        return True

    def _blocked(self, vid: str, lane: str, res: dict[str, dict[int, Any]]) -> bool:
        """Safety net for a planned lane change: traffic the plan does not control (an
        LC2013 cut-in) must not be where the vehicle is about to enter (braking-distance
        check at full deceleration); vehicles of other running plans were cross-checked."""
        me = res[vid]
        x_m = me[_POS] + self.lane_map[me[_LANE]][1]
        v_m = me[_SPEED]
        my = self.vtypes[vid]
        S = self.S
        for oid, r in res.items():
            li, off = self.lane_map[r[_LANE]]
            if oid == vid or LANES[li] != lane or oid in self.owner:
                continue
            x_o, v_o = r[_POS] + off, r[_SPEED]
            if abs(x_o - x_m) > 150.0:
                continue
            ot = self.vtypes[oid]
            if x_o >= x_m:  # o ahead
                gap = x_o - self.length[ot] - x_m
                need = S + max(0.0, v_m * v_m - v_o * v_o) / self.decel[my]
            else:
                gap = x_m - self.length[my] - x_o
                need = S + max(0.0, v_o * v_o - v_m * v_m) / self.decel[ot]
            if gap < need:
                return True
        return False

    def after_step(self, veh_api: Any, k: int, res: dict[str, dict[int, Any]]) -> None:
        t = k * self.dt
        lane_map = self.lane_map
        gone = []
        for vid, tr in self.tracks.items():
            r = res.get(vid)
            if r is None:
                gone.append(vid)  # left the network: no plan controls it any more
                continue
            if tr.requested and not tr.changed:
                complete_lane_change(veh_api, self.geo, self._m.lane_map, tr, r)
            li, off = lane_map[r[_LANE]]
            d = abs(r[_POS] + off - tr.px[min(k - tr.k0, len(tr.px) - 1)])
            if d > self.stats.max_divergence_m:
                self.stats.max_divergence_m = d
        for vid in gone:
            del self.tracks[vid]
            act = self.owner.pop(vid, None)
            if act is not None:
                act.ids.discard(vid)
        for act in [a for a in self.active if t + 1e-9 >= a.release_at or not a.ids]:
            self._release(veh_api, act, res, t)
        self._merged(veh_api, res)
        rows = self._lanes(res)
        self._decide_ramp(veh_api, t, k, res, rows)
        self._gap_accept(veh_api, t, res, rows)
        self._guard(veh_api, t, res, rows)  # after deciding: a plan unsafe from its start never runs
        self._relax(veh_api, t, k, res, rows)

    def _relax(self, veh_api: Any, t: float, k: int, res: dict[str, dict[int, Any]],
               rows: list[list[tuple[float, str]]]) -> None:
        """Plans leave S_safe (1.24 m) between vehicles; IDM (minGap 2 m, τ 1 s) would brake
        hard to restore its own gap at once.  A released vehicle closer to its leader than
        IDM's desired gap gets τ and minGap that fit the gap it has, regained at
        ``RELAX_RATE`` (SUMO's per-vehicle ``setTau`` / ``setMinGap``)."""
        if self.relax_new:
            for li in (1, 2):
                row = rows[li]
                for (xf, f), (xl, lead) in zip(row, row[1:], strict=False):
                    if f not in self.relax_new or f in self.owner:
                        continue
                    gap = xl - self.length[self.vtypes[lead]] - xf
                    if res[f][_SPEED] > res[lead][_SPEED] + 0.5:
                        continue  # closing in: IDM's full caution is needed
                    v = max(res[f][_SPEED], 1.0)
                    mg = min(self.min_gap, max(0.5, gap - 0.5))
                    tau = min(self.tau, max(0.1, (gap - mg) / v))
                    if tau < self.tau or mg < self.min_gap:
                        self.relax[f] = (t, tau, mg)
                        veh_api.setTau(f, tau)
                        veh_api.setMinGap(f, mg)
                        self.stats.relaxed += 1
            self.relax_new.clear()
        if self.relax and k % 10 == 0:
            for vid, (t0, tau0, mg0) in list(self.relax.items()):
                if vid not in res:
                    del self.relax[vid]
                    continue
                if vid in self.owner:
                    continue
                tau = min(self.tau, tau0 + RELAX_RATE * (t - t0))
                mg = min(self.min_gap, mg0 + 2 * RELAX_RATE * (t - t0))
                veh_api.setTau(vid, tau)
                veh_api.setMinGap(vid, mg)
                if tau >= self.tau and mg >= self.min_gap:
                    del self.relax[vid]

    def _lanes(self, res: dict[str, dict[int, Any]]) -> list[list[tuple[float, str]]]:
        """Vehicles per lane index (ramp, outer, inner), sorted by x."""
        rows: list[list[tuple[float, str]]] = [[], [], []]
        lane_map = self.lane_map
        for vid, r in res.items():
            li, off = lane_map[r[_LANE]]
            rows[li].append((r[_POS] + off, vid))
        for row in rows:
            row.sort()
        return rows

    def _merged(self, veh_api: Any, res: dict[str, dict[int, Any]]) -> None:
        """Ramp vehicles that have entered the outer lane leave the ramp bookkeeping."""
        for vid in list(self.merging):
            r = res.get(vid)
            how = self.merging[vid]
            if r is None:
                del self.merging[vid]
                continue
            if self.lane_map[r[_LANE]][0] != 0:
                if how == "gap?":
                    self.stats.merged_gap += 1
                    veh_api.setLaneChangeMode(vid, LC_MODE_DEFAULT)
                    veh_api.setSpeed(vid, -1)
                    self.merging[vid] = "gap"
                elif how == "plan":
                    self.stats.merged_plan += 1
                    self.merging[vid] = "done"
                elif how == "free":
                    self.stats.merged_free += 1
                    self.merging[vid] = "done"
                elif how == "lc":
                    self.stats.merged_lc2013 += 1
                    self.merging[vid] = "gap"
                self.waiting.discard(vid)
            elif how == "gap?":
                self.merging.pop(vid)  # SUMO did not change lanes: judged again from scratch
        for vid in [v for v, h in self.merging.items() if h in ("gap", "done")]:
            r = res.get(vid)
            if r is None or self.lane_map[r[_LANE]][1] > 0.0 or r[_POS] > 50.0:
                del self.merging[vid]

    def _guard(self, veh_api: Any, t: float, res: dict[str, dict[int, Any]],
               rows: list[list[tuple[float, str]]]) -> None:
        """The roadside unit's safety net: a plan covers at most six vehicles, and traffic it
        does not control (a braking leader, an LC2013 cut-in) can close in on a planned
        vehicle that follows its plan blindly.  When a planned vehicle could no longer stop
        behind a leader outside every running plan (the leader braking at its Table 1
        deceleration, the follower at its own after ``GUARD_REACTION`` s), the whole plan is
        aborted and its vehicles return to IDM (R is asked again); counted
        as ``aborts_guard``.  Leaders in another running plan were cross-checked at adoption."""
        if not self.owner:
            return
        for f in self._unsafe(res, rows):
            act = self.owner.get(f)
            if act is None:
                continue
            rt = res.get(act.target)
            if rt is not None and self.lane_map[rt[_LANE]][0] == 0 and act.target in act.ids:
                # R has not merged yet: the plan is void, R is planned afresh.
                self._release(veh_api, act, res, t)
                self.stats.aborts += 1
                self.stats.aborts_guard += 1
            else:
                # R has merged: only f leaves the plan (back to IDM, it brakes for its
                # leader); the others go on, and planned vehicles behind f now have an
                # unplanned leader (this guard) and meet f in ``_blocked``.
                self._release(veh_api, act, res, t, only=f)
                self.stats.partial_aborts += 1

    def _unsafe(self, res: dict[str, dict[int, Any]], rows: list[list[tuple[float, str]]],
                only: _Active | None = None, extra: float = 0.0) -> list[str]:
        """Planned vehicles (of ``only`` if given) too close to a leader outside every plan
        (``extra`` s of reaction time on top of ``GUARD_REACTION``: headroom at adoption)."""
        S, decel, vtypes = self.S, self.decel, self.vtypes
        hit: list[str] = []
        owner = self.owner
        for row in rows:
            for (xf, f), (xl, lead) in zip(row, row[1:], strict=False):
                act = owner.get(f)
                if act is None or lead in owner or (only is not None and act is not only):
                    continue
                vf, vl = res[f][_SPEED], res[lead][_SPEED]
                tl = vtypes[lead]
                gap = xl - self.length[tl] - xf
                brake = vf * vf / (2 * decel[vtypes[f]]) - vl * vl / (2 * decel[tl])
                if gap < S + (GUARD_REACTION + extra) * vf + max(0.0, brake):
                    hit.append(f)
        return hit

    def _release(self, veh_api: Any, act: _Active, res: dict[str, dict[int, Any]], t: float,
                 only: str | None = None) -> None:
        """Hand the vehicles of ``act`` (or just ``only``) back to IDM + LC2013."""
        if only is None and act in self.active:
            self.active.remove(act)
        for vid in [only] if only is not None else list(act.ids):
            if self.owner.get(vid) is not act:
                continue
            act.ids.discard(vid)
            tr = self.tracks.pop(vid, None)
            del self.owner[vid]
            r = res.get(vid)
            if r is None:
                continue
            on_ramp = self.lane_map[r[_LANE]][0] == 0
            if tr is not None and tr.to_lane is not None and LANES[self.lane_map[r[_LANE]][0]] != tr.to_lane:
                self.stats.lane_failures += 1
                if len(self.stats.failures) < 20:
                    self.stats.failures.append({"time": round(t, 1), "vehicle": vid, "what": "lane change"})
            veh_api.setSpeed(vid, -1)
            veh_api.setSpeedMode(vid, SPEED_MODE_DEFAULT)
            if not on_ramp:
                self.relax_new.add(vid)
            keep = on_ramp and vid not in self.free
            veh_api.setLaneChangeMode(vid, LC_MODE_PLAN if keep else LC_MODE_DEFAULT)
            if vid == act.target and on_ramp:
                self.merging.pop(vid, None)
                self.next_ask[vid] = t  # asked again at once

    def _adopt(self, veh_api: Any, p: Plan, R: str, t: float, k: int) -> _Active:
        release = t + _last(p, self.P) + RELEASE_AFTER
        new = tracks(p, t, self.v_max, (k, math.ceil(release / self.dt) + 2, self.dt))
        act = _Active(R, p, set(new), t, release, release)
        for vid, tr in new.items():
            tr.k0 = k  # sample index 0 is the decision step
            self.tracks[vid] = tr
            self.owner[vid] = act
            veh_api.setSpeedMode(vid, SPEED_MODE_PLAN)
            veh_api.setLaneChangeMode(vid, LC_MODE_PLAN)
        self.active.append(act)
        self.waiting.discard(R)
        self.merging[R] = "plan"
        return act

    # -- decisions ------------------------------------------------------------------------

    def _decide_ramp(self, veh_api: Any, t: float, k: int, res: dict[str, dict[int, Any]],
                     rows: list[list[tuple[float, str]]]) -> None:
        """Front to back over the ramp vehicles past ``CONTROL_X``: each unplanned one is
        asked (every ``REPLAN_PERIOD`` s) once every ramp vehicle ahead of it is planned."""
        ramp = rows[0]
        blocked = False  # an unplanned ramp vehicle ahead: FIFO, no plan for the ones behind
        for x_R, R in reversed(ramp):
            if x_R < CONTROL_X:
                break
            if R in self.owner:
                continue
            if R in self.free:
                blocked = True
                continue
            if blocked:  # behind an unplanned ramp vehicle: no plan, but gap acceptance
                if R not in self.waiting:
                    self.waiting.add(R)
                    self.stats.waited_behind += 1
                continue
            blocked = True
            v_R = res[R][_SPEED]
            if R in self.waiting and v_R < 0.05:
                since = self.still_since.setdefault(R, t)
                if t - since >= STUCK_RELEASE:
                    self.waiting.discard(R)
                    self.free.add(R)
                    self.merging[R] = "free"
                    veh_api.setLaneChangeMode(R, LC_MODE_DEFAULT)
                    veh_api.setSpeed(R, -1)
                    self.stats.forced_releases += 1
                    continue
            else:
                self.still_since.pop(R, None)
            if t + 1e-9 < self.next_ask.get(R, -math.inf) or self.merging.get(R) == "gap?":
                continue
            self.next_ask[R] = t + REPLAN_PERIOD
            if self._ask(veh_api, t, k, res, rows, R, x_R, v_R):
                blocked = False

    def _ask(self, veh_api: Any, t: float, k: int, res: dict[str, dict[int, Any]],
             rows: list[list[tuple[float, str]]], R: str, x_R: float, v_R: float) -> bool:
        st = self.stats
        st.decisions += 1
        _OCC_CACHE.clear()
        rv = Vehicle(R, self.vtypes[R], "ramp", x_R, v_R)
        outer = tuple(Vehicle(vid, self.vtypes[vid], "outer", x, res[vid][_SPEED])
                      for x, vid in rows[1] if x <= MAIN_ZONE_HI)
        inner = tuple(Vehicle(vid, self.vtypes[vid], "inner", x, res[vid][_SPEED])
                      for x, vid in rows[2] if x <= MAIN_ZONE_HI)
        state = MergeState(rv, outer, inner)
        try:
            # §3.2.1 scores a vehicle by its arrival time at its own speed: a mainline
            # vehicle at rest cannot be p (it stays in the state as a neighbour).
            moving = MergeState(rv, tuple(v for v in outer if v.v > 0.0), inner)
            cands = candidates(FLOAT, self.P, moving)
        except Undefined:  # R itself at rest upstream of the acceleration lane (Eq 19)
            cands = None
        first_reason = None
        if cands is not None and not cands:
            st.no_candidate += 1
            first_reason = "no moving mainline vehicle" if outer else "no mainline vehicle"
        v_min, a_R = float(self.P.v_min), float(self.P.types[rv.vtype].accel)
        if cands and v_R < v_min and (max(x_R, 0.0) + (v_min * v_min - v_R * v_R) / (2 * a_R)
                                      + v_min * self.dt > float(self.P.L_b)):
            # Every case merges R at v_merge >= v_min (Eq 15) after accelerating at most at
            # its maximum: from here it cannot do so before the lane end, whatever p is.
            cands, first_reason = [], "lane.end: v_min out of reach before L_b"
        for n_cand, p in enumerate(cands or ()):
            if n_cand >= MAX_CANDIDATES:
                st.candidate_cap += 1
                first_reason = first_reason or "candidate budget"
                break
            pl, why = try_candidate(self.P, neighbourhood(state, p))
            if pl is None:
                if "undefined" in why:
                    st.undefined += 1
                first_reason = first_reason or why
                continue
            if _last(pl) > MAX_PLAN_TIME:
                # e.g. a lane change at S_p / v_p of a p crawling in a jam: no roadside unit
                # commits vehicles that far ahead (and the per-step samples would not fit).
                st.rejected_long += 1
                first_reason = first_reason or "plan longer than MAX_PLAN_TIME"
                continue
            vm, xm = float(pl.v_merge), float(pl.merge_x)  # type: ignore[arg-type]
            if xm + vm * self.dt + vm * vm / (2 * self.decel[rv.vtype]) > float(self.P.L_b):
                # Abortable merges only: if traffic outside the plan blocks R at x_merge, R
                # must still be able to stop before the lane end at its Table 1 deceleration
                # (SUMO would stop it dead at the end, and a ramp vehicle behind could not).
                st.rejected_late += 1
                first_reason = first_reason or "merge too late to stop before L_b if blocked"
                continue
            if not self._keeps_speed(pl, R):
                st.rejected_slow += 1
                first_reason = first_reason or "a mainline vehicle would end below v_min"
                continue
            shared = set(pl.ids) & self.owner.keys()
            if any(self.owner[v].target == v for v in shared):
                st.rejected_locked += 1  # never take over another plan's ramp vehicle
                first_reason = first_reason or "locked"
                continue
            # The running plans keep their guarantees: every vehicle they still control
            # (those ``pl`` takes over excepted) keeps S_safe to every vehicle of ``pl``
            # up to the earlier release (``pl``'s own pairs are checked by ``reference``).
            release = t + _last(pl, self.P) + RELEASE_AFTER
            touched = self._chain(pl, t, release, shared)
            if touched is None:
                st.rejected_cross += 1
                first_reason = first_reason or "conflicts with a running plan"
                continue
            chained = bool(self.active)
            taken = {v: self.owner[v] for v in shared}
            for v, a in taken.items():
                a.ids.discard(v)
                self.tracks.pop(v, None)
                del self.owner[v]
            act = self._adopt(veh_api, pl, R, t, k)
            if self._unsafe(res, rows, act, ADOPT_HEADROOM):
                self._release(veh_api, act, res, t)
                st.rejected_guard += 1
                first_reason = first_reason or "safety net"
                if taken:  # the vehicles it took over are back to IDM: their old plans end too
                    for a in {id(a): a for a in taken.values()}.values():
                        self._release(veh_api, a, res, t)
                        st.aborts += 1
                        st.aborts_guard += 1
                continue
            for a in touched:
                self._hold(a, release)
            st.takeovers += len(taken)
            st.candidate_rank[str(n_cand)] += 1
            st.adopted += 1
            st.chained += chained
            st.paths[why] += 1
            self.still_since.pop(R, None)
            return True
        if cands is None:
            st.undefined += 1
            first_reason = "undefined: R at rest upstream of the acceleration lane"
        st.fallback += 1
        st.fail_reasons[first_reason or "no mainline vehicle"] += 1
        if R not in self.had_fallback:
            self.had_fallback.add(R)
            st.ramp_vehicles_fallback += 1
        self.waiting.add(R)
        return False

    def _seek(self, res: dict[str, dict[int, Any]], outer: list[tuple[float, str]], i: int,
              x_R: float, tR: str) -> float:
        """Speed that brings a waiting R beside the longest outer-lane gap within
        ``SEEK_RANGE`` m: the gap's speed plus ``SEEK_GAIN`` × the distance to its middle."""
        best: tuple[float, float, float] | None = None  # (length, middle for R's front, speed)
        n = len(outer)
        for j in range(max(0, i - 3), min(n, i + 3) + 1):
            lead = outer[j] if j < n else None
            fol = outer[j - 1] if j > 0 else None
            front = lead[0] - self.length[self.vtypes[lead[1]]] if lead else x_R + 2 * SEEK_RANGE
            back = fol[0] if fol else x_R - 2 * SEEK_RANGE
            middle = (front + back + self.length[tR]) / 2
            if abs(middle - x_R) > SEEK_RANGE:
                continue
            v = res[fol[1]][_SPEED] if fol else (res[lead[1]][_SPEED] if lead else self.v_max)
            if best is None or front - back > best[0]:
                best = (front - back, middle, v)
        if best is None:
            return self.v_max
        return min(self.v_max, best[2] + SEEK_GAIN * (best[1] - x_R))

    def _gap_accept(self, veh_api: Any, t: float, res: dict[str, dict[int, Any]],
                    rows: list[list[tuple[float, str]]]) -> None:
        """Fallback in traffic: a waiting R on the acceleration lane merges as soon as the
        outer-lane gap beside it is already safe for the ACTUAL SUMO states: to the leader
        l, gap ≥ S_safe + v_R τ + v_R²/(2 b_R) − v_l²/(2 b_l); from the follower f,
        gap ≥ S_safe + v_f τ + v_f²/(2 b_f) − v_R²/(2 b_R) (b the Table 1 decelerations,
        τ = ``GAP_REACTION``: whichever brakes, the other can stop with S_safe to spare).
        Neither neighbour may be in a running plan (it would not react to R).  Counted as
        ``gap_accepts``.

        While it waits on the acceleration lane R is commanded (default speed mode, so SUMO's
        safe speed behind a leader still applies) towards the longest nearby gap
        (``_seek``), never faster than lets it stop at ``WAIT_DECEL`` × decel ``WAIT_STOP`` m
        before the lane end: it keeps moving, lined up with the gap it may take."""
        if not self.waiting:
            return
        S, tau, L_b = self.S, GAP_REACTION, float(self.P.L_b)
        outer = rows[1]
        xs = [x for x, _ in outer]
        for x_R, R in rows[0]:
            if R not in self.waiting or x_R < 0.0 or self.merging.get(R) in ("gap?", "free", "plan"):
                continue
            v_R = res[R][_SPEED]
            tR = self.vtypes[R]
            i = bisect_right(xs, x_R)
            v_stop = math.sqrt(2 * WAIT_DECEL * self.decel[tR] * max(0.0, L_b - WAIT_STOP - x_R))
            # At least v_min while it can still stop: R stays within reach of a plan (Eq 15).
            v_min = float(self.P.v_min)
            veh_api.setSpeed(R, max(0.0, min(max(self._seek(res, outer, i, x_R, tR), v_min), v_stop)))
            if x_R + v_R * self.dt > L_b:
                continue
            ok = True
            if i < len(outer):
                lead = outer[i][1]
                tl = self.vtypes[lead]
                v_l = res[lead][_SPEED]
                gap = outer[i][0] - self.length[tl] - x_R
                brake = v_R * v_R / (2 * self.decel[tR]) - v_l * v_l / (2 * self.decel[tl])
                need = S + v_R * tau + max(0.0, brake)
                ok = gap >= need and lead not in self.owner
            if ok and i > 0:
                fol = outer[i - 1][1]
                tf = self.vtypes[fol]
                v_f = res[fol][_SPEED]
                gap = x_R - self.length[tR] - outer[i - 1][0]
                brake = v_f * v_f / (2 * self.decel[tf]) - v_R * v_R / (2 * self.decel[tR])
                need = S + v_f * tau + max(0.0, brake)
                ok = gap >= need and fol not in self.owner
            how = self.merging.get(R)
            if ok:
                if how == "lc":
                    veh_api.setLaneChangeMode(R, LC_MODE_PLAN)
                self.merging[R] = "gap?"
                self.stats.gap_accepts += 1
                continue
            # No safe gap now: LC2013 (SUMO's own secure-gap merge, with cooperative
            # followers) may merge R, but only while no planned vehicle is beside it.
            near = [outer[j][1] for j in (i - 2, i - 1, i, i + 1) if 0 <= j < len(outer)
                    and abs(outer[j][0] - x_R) < LC_CLEAR]
            want = WAIT_LC2013 and not any(v in self.owner for v in near)
            if want and how != "lc":
                veh_api.setLaneChangeMode(R, LC_MODE_DEFAULT)
                self.merging[R] = "lc"
            elif not want and how == "lc":
                veh_api.setLaneChangeMode(R, LC_MODE_PLAN)
                del self.merging[R]


# --- one run ----------------------------------------------------------------------------


@dataclass
class _Meas:
    warmup: float
    end: float
    dt: float
    decel_dv: dict[str, float]
    x_in: dict[str, float]
    measured: set[str]
    t_in: dict[str, float] = field(default_factory=dict)
    t_out: dict[str, float] = field(default_factory=dict)
    veh: dict[str, list[Any]] = field(default_factory=dict)
    emergency: int = 0
    emergency_max: float = 0.0
    v_sum: dict[str, float] = field(default_factory=lambda: {"main": 0.0, "ramp": 0.0})
    v_n: dict[str, int] = field(default_factory=lambda: {"main": 0, "ramp": 0})
    bins: dict[int, list[float]] = field(default_factory=dict)
    fuel_mg: float = 0.0
    through: int = 0
    trace: list[tuple[float, float, float, int, int]] = field(default_factory=list)


def _options(spec: RunSpec, net: Path, routes: Path, trip: Path, P: Params) -> list[str]:
    opts = sumo_options(net, routes, P)
    opts[opts.index("--seed") + 1] = str(spec.seed)
    end = spec.warmup + spec.duration + DRAIN
    return [*opts, "--end", repr(end), "--tripinfo-output", str(trip),
            "--tripinfo-output.write-unfinished", "true"]


def run(spec: RunSpec, P: Params = DEFAULT) -> dict[str, Any]:
    """Simulate ``spec`` in this process's libsumo and return its measurements."""
    import libsumo

    if spec.strategy not in STRATEGIES:
        raise ValueError(f"unknown strategy {spec.strategy!r}")
    wall0 = time.perf_counter()
    geo = geometry(P)
    net = build_network(P)
    demand = Demand(spec.mainline, spec.ramp, spec.warmup + spec.duration, spec.seed, spec.truck_share)
    deps = departures(demand)
    vtypes = {d.id: d.vtype for d in deps}
    tmp = Path(tempfile.mkdtemp(prefix="mergeproof-exp-"))
    try:
        routes, trip = tmp / "demand.rou.xml", tmp / "tripinfo.xml"
        routes.write_text(demand_xml(demand, P, geo), encoding="utf-8")
        opts = _options(spec, net, routes, trip, P)
        if libsumo.isLoaded():
            libsumo.load(opts)
        else:
            libsumo.start(["sumo", *opts])
        out = _simulate(spec, P, geo, deps, vtypes)
        libsumo.load(["-n", str(net), "--no-step-log", "true", "--end", "0"])  # flush tripinfo
        out["tripinfo"] = _tripinfo(trip, spec.warmup, P)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    out["wall_s"] = round(time.perf_counter() - wall0, 2)
    return out


def _simulate(
    spec: RunSpec, P: Params, geo: Geometry, deps: list[Any], vtypes: dict[str, str]
) -> dict[str, Any]:
    import libsumo

    veh_api, sim = libsumo.vehicle, libsumo.simulation
    dt = float(P.step)
    lane_map = {lid: (LANES.index(lane), off) for lid, (lane, off) in geo.lane_offsets().items()}
    measured = {d.id for d in deps if d.depart >= spec.warmup - 1e-9}
    m = _Meas(
        warmup=spec.warmup, end=spec.warmup + spec.duration, dt=dt,
        decel_dv={d.id: (float(P.types[d.vtype].decel) + 1e-6) * dt for d in deps},
        x_in={d.id: section(d.origin, P)[0] for d in deps}, measured=measured,
    )
    ctl = Preemptive(P, geo, vtypes, lane_map) if spec.strategy == "preemptive" else None
    collisions: list[dict[str, Any]] = []
    seen: set[frozenset[str]] = set()
    res: dict[str, dict[int, Any]] = {}
    n_steps = round((spec.warmup + spec.duration + DRAIN) / dt)
    k_warm, k_end = round(spec.warmup / dt), round((spec.warmup + spec.duration) / dt)
    k_trace = round((spec.warmup + TRACE_SPAN) / dt)
    sim_time = ctl_time = 0.0
    step, get_all, departed, arrived = (libsumo.simulationStep, veh_api.getAllSubscriptionResults,
                                        sim.getDepartedIDList, sim.getArrivedIDList)
    get_collisions, subscribe = sim.getCollisions, veh_api.subscribe
    for k in range(1, n_steps + 1):
        t = k * dt
        if ctl is not None:
            c0 = time.perf_counter()
            ctl.before_step(veh_api, k, res)
            ctl_time += time.perf_counter() - c0
        s0 = time.perf_counter()
        step()
        sim_time += time.perf_counter() - s0
        for vid in departed():
            subscribe(vid, _SUBSCRIBED)
            if ctl is not None:
                ctl.departed(veh_api, vid)
        for vid in arrived():
            m.veh.pop(vid, None)
        res = get_all()
        cols = get_collisions()
        if cols:
            for c in cols:
                key = frozenset((c.collider, c.victim))
                if key not in seen:
                    seen.add(key)
                    row = {"time": round(t, 1), "collider": c.collider, "victim": c.victim,
                           "lane": c.lane, "pos": round(c.pos, 2)}
                    if ctl is not None:
                        row.update(ctl.classify(c.collider, c.victim))
                    collisions.append(row)
        _measure(m, t, res, lane_map, k_warm <= k < k_end,
                 spec.trace and k_warm <= k < k_trace and k % TRACE_EVERY == 0)
        if ctl is not None:
            c0 = time.perf_counter()
            ctl.after_step(veh_api, k, res)
            ctl_time += time.perf_counter() - c0
        if k >= k_end and k % 10 == 0 and not any(s[3] and s[0] < X_OUT for s in m.veh.values()) \
                and not sim.getPendingVehicles():
            break  # the drain is over: every measured vehicle has left the measured section
    pending = len(sim.getPendingVehicles())
    out: dict[str, Any] = {"spec": asdict(spec), "collisions": collisions, "pending_end": pending,
                           "expected": len(deps), "n_measured": len(measured)}
    out.update(_summary(m, P))
    out["step_time_s"] = round(sim_time, 2)
    out["control_time_s"] = round(ctl_time, 2)
    if ctl is not None:
        st = ctl.stats
        out["control"] = {**{k: v for k, v in asdict(st).items()
                             if k not in ("paths", "failures", "fail_reasons", "candidate_rank")},
                          "candidate_rank": {k: st.candidate_rank[k]
                                             for k in sorted(st.candidate_rank, key=int)},
                          "paths": dict(sorted(st.paths.items())),
                          "fail_reasons": dict(st.fail_reasons.most_common()),
                          "failures": st.failures[:20]}
        out["control"]["max_divergence_m"] = round(st.max_divergence_m, 4)
    if spec.trace:
        out["trace"] = m.trace
    return out


def _measure(m: _Meas, t: float, res: dict[str, dict[int, Any]], lane_map: dict[str, tuple[int, float]],
             in_window: bool, tracing: bool) -> None:
    """One step's observations.  Per vehicle ``m.veh`` holds [x_prev, v_prev, x_in, measured,
    origin ("main" / "ramp"), dv of a full-decel step, braking now]."""
    dt, veh = m.dt, m.veh
    b = int((t - m.warmup) // SPEED_BIN)
    v_sum, v_n, t_in, t_out = m.v_sum, m.v_n, m.t_in, m.t_out
    acc = m.bins.setdefault(b, [0.0, 0]) if in_window else None
    for vid, r in res.items():
        li, off = lane_map[r[_LANE]]
        x, v = r[_POS] + off, r[_SPEED]
        s = veh.get(vid)
        if s is None:
            s = veh[vid] = [x, v, m.x_in[vid], vid in m.measured, "ramp" if vid[0] == "r" else "main",
                            m.decel_dv[vid], False]
            xp = vp = None
        else:
            xp, vp = s[0], s[1]
            s[0], s[1] = x, v
            if s[3]:
                x_in = s[2]
                if xp < x_in <= x:
                    t_in[vid] = t - dt + dt * (x_in - xp) / (x - xp)
                if xp < X_OUT <= x:
                    t_out[vid] = t - dt + dt * (X_OUT - xp) / (x - xp)
        if not in_window:
            continue
        m.fuel_mg += r[_FUEL] * dt
        if xp is not None:
            if xp < X_OUT <= x:
                m.through += 1
            drop = vp - v
            if drop > s[5]:
                if not s[6]:
                    m.emergency += 1
                s[6] = True
                if drop / dt > m.emergency_max:
                    m.emergency_max = drop / dt
            else:
                s[6] = False
        if s[2] <= x <= X_OUT:
            o = s[4]
            v_sum[o] += v
            v_n[o] += 1
            if o == "main":
                acc[0] += v  # type: ignore[index]
                acc[1] += 1  # type: ignore[index]
        if tracing and li < 2:
            m.trace.append((round(t, 1), round(x, 1), round(v, 2), li, 1 if vid[0] == "r" else 0))


def _summary(m: _Meas, P: Params) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for origin in ("main", "ramp"):
        _, segs = section(origin, P)
        t_min = free_flow_time(segs)
        acts = [m.t_out[v] - m.t_in[v] for v in m.t_out
                if v in m.t_in and (v[0] == "r") == (origin == "ramp")]
        out[f"{origin}_delay"] = mean_delay(acts, t_min)
        out[f"{origin}_n"] = len(acts)
        out[f"{origin}_t_min"] = round(t_min, 3)
        out[f"{origin}_speed"] = m.v_sum[origin] / m.v_n[origin] if m.v_n[origin] else math.nan
    duration = m.end - m.warmup
    out["fuel_g"] = m.fuel_mg / 1000.0
    out["throughput_vph"] = m.through * 3600.0 / duration
    out["emergency_braking"] = m.emergency
    out["emergency_max_decel"] = round(m.emergency_max, 2)
    out["speed_series"] = [[round(k * SPEED_BIN, 1), s / n] for k, (s, n) in sorted(m.bins.items())]
    return out


def _tripinfo(path: Path, warmup: float, P: Params) -> dict[str, Any]:
    """timeLoss and the insertion backlog (departDelay) of the measured vehicles."""
    acc: dict[str, dict[str, list[float]]] = {
        o: {"timeLoss": [], "departDelay": []} for o in ("main", "ramp")
    }
    if path.is_file():
        for el in ET.parse(path).getroot().iter("tripinfo"):
            delay = float(el.get("departDelay", 0.0))
            if float(el.get("depart", 0.0)) - delay < warmup - 1e-9:
                continue
            o = "ramp" if el.get("id", "")[0] == "r" else "main"
            acc[o]["timeLoss"].append(float(el.get("timeLoss", 0.0)))
            acc[o]["departDelay"].append(delay)
    out: dict[str, Any] = {}
    for o, d in acc.items():
        out[f"{o}_timeLoss"] = mean_delay(d["timeLoss"], 0.0)
        out[f"{o}_departDelay_mean"] = mean_delay(d["departDelay"], 0.0)
        out[f"{o}_departDelay_max"] = max(d["departDelay"], default=math.nan)
        out[f"{o}_finished"] = len(d["timeLoss"])
    return out


__all__ = [
    "CONTROL_X", "STRATEGIES", "RunSpec", "crossing", "free_flow_time", "mean_delay", "mean_speed", "run",
    "section",
]
