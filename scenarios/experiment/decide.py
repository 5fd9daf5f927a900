"""One decision of the ``preemptive`` strategy: ramp vehicle R handed to ``reference``.

The whole state (R and every mainline vehicle up to ``MAIN_ZONE_HI``) is checked against
the proofs' domain (``strategies.domain.in_domain``) and counted (``out_of_domain``,
``adopted_out_of_domain``): SPEC §3, a decision outside it is counted, never silently
taken.  The candidates p are tried in the §3.2.1 order, then the gaps of the outer lane
(``gap.accept``); each plan is ``strategies.controllers.decide`` and, as in
``strategies.controllers.plan``, it must keep ``strategies.safety.traffic_conditions``
against the whole state.  The experiment adds
filters of its own (module docstring of ``scenarios.experiment``), each counted.
"""

from __future__ import annotations

import math
import time
from typing import TYPE_CHECKING, Any

from scenarios.experiment.observe import LaneRows
from scenarios.experiment.plans import OCC_CACHE, RELEASE_AFTER, last_time
from scenarios.experiment.shielding import Move
from scenarios.replay_sumo import SPEED, Results
from scenarios.replay_tracks import EPS_T
from strategies.arith import FLOAT, Undefined
from strategies.cases import Ctx, Infeasible, plan_for
from strategies.controllers import decide
from strategies.domain import in_domain
from strategies.plan import LANES, Plan
from strategies.safety import failing, traffic_conditions
from strategies.state import MergeState, Neighbourhood, Vehicle, candidates, gaps, neighbourhood

if TYPE_CHECKING:
    from scenarios.experiment.driver import Preemptive

MAIN_ZONE_HI = 300.0  # m: mainline vehicles up to here are in the controller's state
MAX_PLAN_TIME = 60.0  # s: plans whose last breakpoint / lane change comes later are not adopted
# The roadside unit's compute budget per decision: the first MAX_CANDIDATES candidates of
# the §3.2.1 order (``strategies.controllers.plan`` tries all; ``candidate_rank`` shows
# which ranks the adopted plans had, ``candidate_cap`` how often the budget ended a search).
MAX_CANDIDATES = 6


def why_not(ctl: Preemptive, nb: Neighbourhood) -> str:
    """Diagnosis for the report only (the decision was ``decide``'s): the case path and the
    first check the plan for p fails, named by ``strategies`` itself (vehicle ids replaced
    by their roles)."""
    x = Ctx(FLOAT, ctl.P, "reference")
    try:
        bad = failing(FLOAT, ctl.P, plan_for(x, nb))
    except Infeasible as e:
        return "/".join(x.path) + ": " + str(e)
    except Undefined as e:
        return "/".join(x.path) + ": undefined " + str(e)
    return "/".join(x.path) + ": " + (roles(bad[0], nb) if bad else "traffic")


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


def state_of(ctl: Preemptive, res: Results, rows: LaneRows, R: str, x_R: float, v_R: float) -> MergeState:
    """The whole state handed to the controller."""
    def row(li: int, lane: str) -> tuple[Vehicle, ...]:
        return tuple(Vehicle(vid, ctl.vtypes[vid], lane, x, res[vid][SPEED]) for x, vid in rows[li]
                     if x <= MAIN_ZONE_HI)
    return MergeState(Vehicle(R, ctl.vtypes[R], "ramp", x_R, v_R), row(1, "outer"), row(2, "inner"))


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


def gates_ok(ctl: Preemptive, pl: Plan, res: Results, rows: LaneRows) -> bool:
    """The shield would make every lane change of ``pl`` as planned if traffic behaves as
    the controller predicts (planned vehicles on their plans, every other vehicle in its
    lane at its speed): ``Shield.change_block`` on the predicted state of the step that
    gates the change.  Without it most §3.2.2 merges (S_safe behind p−1, or S_safe in front
    of a p+1 that brakes less hard than R) are adopted only to be refused at the merge."""
    dt, under = ctl.dt, set(pl.ids) | ctl.owner.keys() | ctl.braking
    for vp in pl.vehicles:
        if vp.lane_change is None or vp.to_lane is None:
            continue
        # The driver gates the change before the step ending at its first step instant
        # (``Track.k_switch``), on the observations of that step's start.
        n = max(1, math.ceil((float(vp.lane_change) - EPS_T) / dt))
        tau = (n - 1) * dt
        pred: Results = {}
        grid: LaneRows = [[], [], []]
        for li, row in enumerate(rows):
            for x, vid in row:
                if vid not in pl.ids:
                    pred[vid] = {SPEED: res[vid][SPEED]}
                    grid[li].append((x + res[vid][SPEED] * tau, vid))
        for w in pl.vehicles:
            v = min(ctl.v_max, max(0.0, float(w.traj.speed(FLOAT, tau))))
            pred[w.id] = {SPEED: v}
            grid[LANES.index(w.lane_at(tau))].append((float(w.traj.position(FLOAT, tau)), w.id))
        for row in grid:
            row.sort()
        me = pred[vp.id][SPEED]
        nxt = min(ctl.v_max, max(0.0, float(vp.traj.speed(FLOAT, tau + dt))))
        x = float(vp.traj.position(FLOAT, tau))
        m = Move(vp.id, vp.vtype, x, me, LANES.index(vp.to_lane))
        if ctl.shield.change_block(grid, pred, m, ctl.clamp_accel(vp.id, (nxt - me) / dt), under):
            return False
    return True


def ask(ctl: Preemptive, veh_api: Any, t: float, k: int, res: Results, rows: LaneRows,
        R: str, x_R: float, v_R: float) -> bool:
    """Decide for R; True if a plan was adopted."""
    st, P = ctl.stats, ctl.P
    st.decisions += 1
    OCC_CACHE.clear()
    state = state_of(ctl, res, rows, R, x_R, v_R)
    d0 = time.perf_counter()
    inside = in_domain(state, P)
    ctl.domain_time += time.perf_counter() - d0
    st.out_of_domain += not inside
    try:
        # §3.2.1 scores a vehicle by its arrival time at its own speed: a mainline
        # vehicle at rest cannot be p (it stays in the state as a neighbour).
        moving = MergeState(state.R, tuple(v for v in state.outer if v.v > 0.0), state.inner)
        cands = candidates(FLOAT, P, moving)
    except Undefined:  # R itself at rest upstream of the acceleration lane (Eq 19)
        cands = None
    first_reason = None
    if cands is not None and not cands:
        st.no_candidate += 1
        first_reason = "no moving mainline vehicle" if state.outer else "no mainline vehicle"
    for n_cand, p in enumerate(cands or ()):
        if n_cand >= MAX_CANDIDATES:
            st.candidate_cap += 1
            first_reason = first_reason or "candidate budget"
            break
        nb = neighbourhood(state, p)
        why = adopt_if(ctl, veh_api, decide(FLOAT, P, nb, "reference"), state, t, k, R, res, rows, inside)
        if why is None:
            st.candidate_rank[str(n_cand)] += 1
            return True
        if first_reason is None:
            first_reason = why_not(ctl, nb) if why == "infeasible" else why
    # No candidate p: the gaps of the outer lane (gap.accept), as ``controllers.plan``.
    for nb in gaps(state):
        pl = decide(FLOAT, P, nb, "reference")
        if adopt_if(ctl, veh_api, pl, state, t, k, R, res, rows, inside) is None:
            return True
    if cands is None:
        st.undefined += 1
        first_reason = "undefined: R at rest upstream of the acceleration lane"
    st.fallback += 1
    st.fail_reasons[first_reason or "no gap either"] += 1
    if R not in ctl.had_fallback:
        ctl.had_fallback.add(R)
        st.ramp_vehicles_fallback += 1
    ctl.waiting.add(R)
    return False


def adopt_if(ctl: Preemptive, veh_api: Any, pl: Plan | None, state: MergeState, t: float, k: int, R: str,
             res: Results, rows: LaneRows, inside: bool) -> str | None:
    """Adopt ``pl`` unless the experiment's checks refuse it (``reject``, ``Preemptive.chain``);
    None if adopted, else why not (counted)."""
    st = ctl.stats
    why = reject(ctl, pl, state, t, R, res, rows)
    if why is not None:
        return why
    assert pl is not None
    release = t + last_time(pl, ctl.P) + RELEASE_AFTER
    shared = set(pl.ids) & ctl.owner.keys()
    touched = ctl.chain(pl, t, release, shared)
    if touched is None:
        st.rejected_cross += 1
        return "conflicts with a running plan"
    st.chained += bool(ctl.active)
    st.takeovers += len(shared)
    ctl.adopt(veh_api, pl, R, t, k, shared)
    for a in touched:
        ctl.hold(a, release)
    st.adopted += 1
    st.adopted_out_of_domain += not inside
    st.paths["/".join(pl.path)] += 1
    return None


def reject(ctl: Preemptive, pl: Plan | None, state: MergeState, t: float, R: str,
           res: Results, rows: LaneRows) -> str | None:
    """Why candidate plan ``pl`` is not adopted (counted), or None; cheapest checks first."""
    st, P = ctl.stats, ctl.P
    if pl is None:
        return "infeasible"
    if not pl.feasible:
        st.undefined += 1
        return "undefined " + pl.note
    if last_time(pl) > MAX_PLAN_TIME:
        # e.g. a lane change at S_p / v_p of a p crawling in a jam: no roadside unit
        # commits vehicles that far ahead (and the per-step samples would not fit).
        st.rejected_long += 1
        return "plan longer than MAX_PLAN_TIME"
    vm, xm = float(pl.v_merge), float(pl.merge_x)  # type: ignore[arg-type]
    if xm + vm * ctl.dt + vm * vm / (2 * ctl.decel[state.R.vtype]) > float(P.L_b):
        # Abortable merges only: if the shield does not let R merge at x_merge, R must
        # still be able to stop before the lane end at its Table 1 deceleration (SUMO
        # would stop it dead at the end, and a ramp vehicle behind could not).
        st.rejected_late += 1
        return "merge too late to stop before L_b if blocked"
    if not ctl.keeps_speed(pl, R):
        st.rejected_slow += 1
        return "a mainline vehicle would end below v_min"
    if any(ctl.owner[v].target == v for v in set(pl.ids) & ctl.owner.keys()):
        st.rejected_locked += 1  # never take over another plan's ramp vehicle
        return "locked"
    if not all(c for _, c in traffic_conditions(FLOAT, P, pl, state)):
        st.rejected_traffic += 1
        return "traffic: a vehicle outside the plan"
    if not entry_ok(ctl, pl, res, rows):
        st.rejected_entry += 1
        return "shield: would be handed back at once"
    if not gates_ok(ctl, pl, res, rows):
        st.rejected_gate += 1
        return "shield: would refuse its lane change as predicted"
    return None


__all__ = ["MAIN_ZONE_HI", "MAX_CANDIDATES", "MAX_PLAN_TIME", "ask"]
