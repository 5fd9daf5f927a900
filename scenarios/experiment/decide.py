"""One round of decisions of the ``preemptive`` strategy: ``strategies.zone.coordinate``.

Every ramp vehicle past ``CONTROL_X`` that is in no plan and due (asked at most every
``REPLAN_PERIOD`` s) is decided in one round, front to back, by the zone coordinator,
against every vehicle already on a decision (``committed``): the running plans'
vehicles along their plans until their release, the waiting ramp vehicles along
their ``fallback``, the vehicles braking under the shield along that braking, and the
ramp vehicles short of the zone at their speed.  The mainline up to ``MAIN_ZONE_HI``
is the state.  Each state is checked against the proofs' domain
(``strategies.domain.in_domain``) and counted (``out_of_domain``,
``adopted_out_of_domain``): SPEC §3, a decision outside it is counted, never silently
taken.  The experiment only narrows the choice (``controllers.plan``'s ``admit`` and
``budget``), each refusal counted: ``reject``.
"""

from __future__ import annotations

import math
import time
from typing import TYPE_CHECKING, Any

from mergeproof.scenarios.experiment.observe import LaneRows
from mergeproof.scenarios.experiment.shielding import Move
from mergeproof.scenarios.replay_sumo import SPEED, Results
from mergeproof.scenarios.replay_tracks import EPS_T
from mergeproof.strategies.arith import FLOAT, Undefined
from mergeproof.strategies.cases import Ctx, Infeasible, plan_for
from mergeproof.strategies.controllers import fallback_of
from mergeproof.strategies.domain import mainline_in_domain, ramp_in_domain
from mergeproof.strategies.kinematics import Trajectory
from mergeproof.strategies.plan import LANES, Plan, VehiclePlan
from mergeproof.strategies.safety import first_failing
from mergeproof.strategies.state import (
    Committed,
    MergeState,
    Neighbourhood,
    Vehicle,
    candidates,
    neighbourhood,
)
from mergeproof.strategies.zone import Zone, coordinate, release, seen_from

if TYPE_CHECKING:
    from mergeproof.scenarios.experiment.driver import Preemptive

CONTROL_X = -300.0  # m on the ramp: where R is handed to the controller
REPLAN_PERIOD = 1.0  # s between two decisions for a ramp vehicle without a plan
MAIN_ZONE_HI = 300.0  # m: mainline vehicles up to here are in the controller's state
MAX_PLAN_TIME = 60.0  # s: plans whose last breakpoint / lane change comes later are not adopted
# The roadside unit's compute budget per decision: the first MAX_CANDIDATES candidates of
# the §3.2.1 order, then the gaps (``controllers.plan`` narrowed by ``budget``).
MAX_CANDIDATES = 6
# The roadside unit's allowance for traffic that is not on a plan (``gates_ok``): in the
# target lane of a planned change, a vehicle behind the mover is taken PREDICT_DRIFT m/s
# faster than now and one ahead of it that much slower, plus PREDICT_FLOOR m, up to the
# gate.  IDM traffic is not at constant speed: a gap.accept plan made at the zone's
# entry gates its merge some 20 s on, and with the plans' 0.05 m margin the merge was
# refused there (1000/600, seed 1: 31 hand-backs; a truck refused at x = 117 m and
# 25 m/s came to rest 4 m short of L_b and waited 416 s, the ramp behind it with it).
PREDICT_DRIFT = 0.3  # m/s
PREDICT_FLOOR = 0.5  # m


def why_not(ctl: Preemptive, nb: Neighbourhood) -> str:
    """Diagnosis for the report only (the decision was the coordinator's): the case path
    and the first check reference's plan for p fails, named by ``strategies`` itself
    (vehicle ids replaced by their roles).  Another controller's decide is opaque here."""
    if ctl.controller.name != "reference":
        return "no plan adopted"
    x = Ctx(FLOAT, ctl.P, "reference", True)
    try:
        bad = first_failing(FLOAT, ctl.P, plan_for(x, nb))
    except Infeasible as e:
        return "/".join(x.path) + ": " + str(e)
    except Undefined as e:
        return "/".join(x.path) + ": undefined " + str(e)
    return "/".join(x.path) + ": " + (roles(bad, nb) if bad else "traffic or the shield's gates")


def roles(name: str, nb: Neighbourhood) -> str:
    """A check's name with vehicle ids replaced by their roles (p, p-1, …)."""
    names = {}
    for role in ("R", "p", "pm1", "pp1", "q", "qp1"):
        v = getattr(nb, role)
        if v is not None:
            names[v.id] = {"pm1": "p-1", "pp1": "p+1", "qp1": "q+1"}.get(role, role)
    head, _, tail = name.partition(":")
    if not tail:
        return name
    parts = tail.replace("->", ":").split(":")
    if head == "gap":
        return f"gap:{parts[0]}:{names.get(parts[1], '?')}->{names.get(parts[2], '?')}"
    return f"{head}:{names.get(parts[0], '?')}"


Lanes = tuple[tuple[Vehicle, ...], tuple[Vehicle, ...]]


def mainline(ctl: Preemptive, res: Results, rows: LaneRows) -> Lanes:
    """The mainline handed to the controller: outer and inner up to ``MAIN_ZONE_HI``."""
    def row(li: int, lane: str) -> tuple[Vehicle, ...]:
        return tuple(Vehicle(vid, ctl.vtypes[vid], lane, x, res[vid][SPEED]) for x, vid in rows[li]
                     if x <= MAIN_ZONE_HI)
    return row(1, "outer"), row(2, "inner")


def braking_to_rest(ctl: Preemptive, vid: str, lane: str, x: float, v: float) -> VehiclePlan:
    """What the shield does with a vehicle in its hands: brake at b_f to rest."""
    b = ctl.decel[ctl.vtypes[vid]]
    segs = ((0.0, -b), (v / b, 0.0)) if v > 0.0 else ((0.0, 0.0),)
    return VehiclePlan(vid, ctl.vtypes[vid], lane, Trajectory(x, v, segs))


def committed(ctl: Preemptive, res: Results, rows: LaneRows, t: float, due: set[str]
              ) -> tuple[Committed, ...]:
    """Every vehicle on a decision already, seen from now (module docstring)."""
    P, out = ctl.P, []
    for act in ctl.active:
        for vp in act.plan.vehicles:
            if vp.id in act.ids and vp.id in res:
                out.append(Committed(seen_from(FLOAT, P, vp, t - act.t_dec), act.release_at - t))
    for li, row in enumerate(rows):
        for x, vid in row:
            v = res[vid][SPEED]
            if vid in ctl.braking:
                out.append(Committed(braking_to_rest(ctl, vid, LANES[li], x, v)))
            elif li == 0 and vid not in due and vid not in ctl.owner:
                R = Vehicle(vid, ctl.vtypes[vid], "ramp", x, v)
                if vid in ctl.waiting:
                    out.append(Committed(fallback_of(FLOAT, P, R, ctl.controller).vehicles[0]))
                else:  # short of the zone: IDM's, at its speed
                    out.append(Committed(VehiclePlan(vid, R.vtype, "ramp", Trajectory.constant(FLOAT, x, v))))
    return tuple(out)


def round_of(ctl: Preemptive, veh_api: Any, t: float, k: int, res: Results, rows: LaneRows,
             due: list[tuple[float, str]]) -> None:
    """Decide for every ramp vehicle of ``due`` ((x, id), any order) in one round."""
    st, P = ctl.stats, ctl.P
    outer, inner = mainline(ctl, res, rows)
    ramp = tuple(Vehicle(R, ctl.vtypes[R], "ramp", x, res[R][SPEED]) for x, R in due)
    cm = committed(ctl, res, rows, t, {R for _, R in due})
    zone = Zone(ramp, outer, inner, cm, frozenset(ctl.braking))
    plans = coordinate(zone, ctl.controller, P, FLOAT, None,
                       lambda pl, state: reject(ctl, pl, state, res, rows) is None, MAX_CANDIDATES)
    n_before = len(cm)
    d0 = time.perf_counter()
    main_inside = mainline_in_domain(MergeState(ramp[0], outer, inner), P)  # one mainline per round
    ctl.domain_time += time.perf_counter() - d0
    for R, pl in zip(sorted(ramp, key=lambda v: (-v.x, v.id)), plans, strict=True):
        st.decisions += 1
        state = MergeState(R, outer, inner)
        d0 = time.perf_counter()
        inside = main_inside and ramp_in_domain(R, P)  # = strategies.domain.in_domain(state)
        ctl.domain_time += time.perf_counter() - d0
        st.out_of_domain += not inside
        if pl.feasible and pl.path != ("fallback",):  # an unchecked controller's may be neither
            st.adopted += 1
            st.chained += n_before > 0
            st.adopted_out_of_domain += not inside
            st.paths["/".join(pl.path)] += 1
            ctl.adopt(veh_api, pl, R.id, t, k, t + float(release(FLOAT, P, pl)))
            n_before += 1
            continue
        st.fallback += 1
        st.fail_reasons[diagnose(ctl, state)] += 1
        if R.id not in ctl.had_fallback:
            ctl.had_fallback.add(R.id)
            st.ramp_vehicles_fallback += 1
        ctl.waiting.add(R.id)


def diagnose(ctl: Preemptive, state: MergeState) -> str:
    """Why R fell back, for the report: the first failing check of the §3.2.1 p."""
    try:
        cands = candidates(FLOAT, ctl.P, state)
    except Undefined:
        ctl.stats.undefined += 1
        return "undefined: R at rest upstream of the acceleration lane"
    if not cands:
        ctl.stats.no_candidate += 1
        return "no gap accepted, no mainline vehicle" if not state.outer else "no gap accepted, no candidate"
    return why_not(ctl, neighbourhood(state, cands[0]))


def first_accel(ctl: Preemptive, pl: Plan, vid: str) -> float:
    """The acceleration ``vid`` holds over the first step of ``pl`` (as the driver commands
    it: the planned speed one step on, within [0, v_max])."""
    vp = pl.vehicle(vid)
    v0 = float(vp.traj.v0)
    v1 = min(ctl.v_max, max(0.0, float(vp.traj.speed(FLOAT, ctl.dt))))
    return ctl.clamp_accel(vid, (v1 - v0) / ctl.dt)


def entry_ok(ctl: Preemptive, pl: Plan, res: Results, rows: LaneRows) -> bool:
    """The shield would not hand ``pl`` back at once: every vehicle of it passes the
    monitor for its first step against everyone ahead (so it enters in Inv)."""
    for vid in pl.ids:
        if vid not in res:
            return False
        li, x = ctl.where(res, vid)
        v = res[vid][SPEED]
        if ctl.shield.command(vid, v, ctl.shield.ahead(rows, res, li, x, vid), first_accel(ctl, pl, vid))[1]:
            return False
    return True


def gates_ok(ctl: Preemptive, pl: Plan, res: Results, rows: LaneRows, since: float = 0.0,
             allowance: bool = True) -> bool:
    """The shield would make every lane change of ``pl`` as planned if traffic behaves as
    the controller predicts (planned vehicles on their plans, every other vehicle in its
    lane at its speed, within the ``PREDICT_DRIFT`` allowance): ``Shield.change_block`` on
    the predicted state of the step that gates the change.  Without it most §3.2.2 merges
    (S_safe behind p−1, or S_safe in front of a p+1 that brakes less hard than R) are
    adopted only to be refused at the merge.  ``since``: how long ``pl`` has run (its
    plan time now; ``bookkeeping.revalidate``); gates already past are not asked.
    ``allowance=False``: traffic on no plan exactly at its speed."""
    dt, under = ctl.dt, set(pl.ids) | ctl.owner.keys() | ctl.braking
    for vp in pl.vehicles:
        if vp.lane_change is None or vp.to_lane is None:
            continue
        # The driver gates the change before the step ending at its first step instant
        # (``Track.k_switch``), on the observations of that step's start.
        n = max(1, math.ceil((float(vp.lane_change) - EPS_T) / dt))
        tau = (n - 1) * dt
        ahead_t = tau - since
        if ahead_t < 0.0:
            continue
        x = float(vp.traj.position(FLOAT, tau))
        to = LANES.index(vp.to_lane)
        d = PREDICT_DRIFT * ahead_t + PREDICT_FLOOR if allowance else 0.0
        pred: Results = {}
        grid: LaneRows = [[], [], []]
        for li, row in enumerate(rows):
            for x_o, vid in row:
                if vid not in pl.ids:
                    pred[vid] = {SPEED: res[vid][SPEED]}
                    x_p = x_o + res[vid][SPEED] * ahead_t
                    if li == to and vid not in under:
                        x_p += d if x_p < x else -d
                    grid[li].append((x_p, vid))
        for w in pl.vehicles:
            v = min(ctl.v_max, max(0.0, float(w.traj.speed(FLOAT, tau))))
            pred[w.id] = {SPEED: v}
            grid[LANES.index(w.lane_at(tau))].append((float(w.traj.position(FLOAT, tau)), w.id))
        for row in grid:
            row.sort()
        me = pred[vp.id][SPEED]
        nxt = min(ctl.v_max, max(0.0, float(vp.traj.speed(FLOAT, tau + dt))))
        m = Move(vp.id, vp.vtype, x, me, LANES.index(vp.to_lane))
        if ctl.shield.change_block(grid, pred, m, ctl.clamp_accel(vp.id, (nxt - me) / dt), under):
            return False
    return True


def reject(ctl: Preemptive, pl: Plan, state: MergeState, res: Results, rows: LaneRows) -> str | None:
    """Why a plan that passed every check of ``reference`` is still not adopted (counted),
    or None; cheapest first.  Each refusal only narrows the choice (``controllers.plan``)."""
    st = ctl.stats
    if not pl.feasible:
        st.undefined += 1
        return "undefined " + pl.note
    if release(FLOAT, ctl.P, pl) > MAX_PLAN_TIME:  # type: ignore[operator]
        # e.g. a lane change at S_p / v_p of a p crawling in a jam: no roadside unit
        # commits vehicles that far ahead (and the per-step samples would not fit).
        st.rejected_long += 1
        return "plan longer than MAX_PLAN_TIME"
    if not ctl.keeps_speed(pl, state.R.id):
        st.rejected_slow += 1
        return "a mainline vehicle would end below v_min"
    if not entry_ok(ctl, pl, res, rows):
        st.rejected_entry += 1
        return "shield: would be handed back at once"
    if not gates_ok(ctl, pl, res, rows):
        st.rejected_gate += 1
        return "shield: would refuse its lane change as predicted"
    return None


__all__ = ["CONTROL_X", "MAIN_ZONE_HI", "MAX_CANDIDATES", "MAX_PLAN_TIME", "PREDICT_DRIFT", "PREDICT_FLOOR",
           "REPLAN_PERIOD", "gates_ok", "round_of"]
