"""One replay from t = 0 to the horizon: decisions, plans in force, the step loop.

Planned vehicles follow their plan exactly (speed mode 32, lane-change mode 0,
``setSpeed`` to the planned speed at the end of each step: with the ballistic update
that reproduces piecewise-constant acceleration); every other vehicle is IDM + LC2013.
Under ``reference`` the runtime shield (``replay_shield``) sees every step first: it
may brake a vehicle, hand the plan back, refuse a lane change, or hold a vehicle
released by a plan until the hand-back condition holds.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

from mergeproof.scenarios.network import Geometry, build_network, float_at_most, geometry
from mergeproof.scenarios.replay_metrics import Metrics, rounded
from mergeproof.scenarios.replay_result import explain, result
from mergeproof.scenarios.replay_script import Scripts
from mergeproof.scenarios.replay_shield import Shield
from mergeproof.scenarios.replay_sumo import (
    LANE,
    LC_MODE_DEFAULT,
    LC_MODE_PLAN,
    POS,
    SPEED,
    SPEED_MODE_DEFAULT,
    SPEED_MODE_PLAN,
    SUBSCRIBED,
    Results,
    Session,
    check_insertion,
    routes_xml,
    sumo_options,
)
from mergeproof.scenarios.replay_tracks import EPS_T, Track, complete_lane_change, tracks
from mergeproof.scenarios.scenario import Scenario
from mergeproof.strategies.arith import FLOAT
from mergeproof.strategies.controllers import CONTROLLERS as BUILTIN_CONTROLLERS
from mergeproof.strategies.controllers import resolve
from mergeproof.strategies.domain import in_domain
from mergeproof.strategies.params import Params
from mergeproof.strategies.plan import LANES, Plan
from mergeproof.strategies.state import MergeState, Vehicle

CONTROLLERS = (*BUILTIN_CONTROLLERS, "none")  # and any ``package.module:attr`` (``controllers.resolve``)
NONE = CONTROLLERS[-1]  # SUMO's own IDM + LC2013: no decisions at all
REPLAN_PERIOD = 1.0  # s between re-plans while the controller answers "fallback"

#: A test's window on the run: called with (t, results) after every step's measurement.
Observer = Callable[[float, Results], None]


def merge_state(
    target: str, vehicles: list[Vehicle], P: Params, fixed: frozenset[str] = frozenset()
) -> MergeState:
    """R and the mainline vehicles by lane (the heavy-flow switch is part of the case logic);
    ``fixed``: the vehicles no plan may include (scripted ones, SPEC §4)."""
    R = next(v for v in vehicles if v.id == target)
    outer = tuple(v for v in vehicles if v.lane == "outer")
    inner = tuple(v for v in vehicles if v.lane == "inner")
    return MergeState(R=R, outer=outer, inner=inner, fixed=fixed)


def decide(state: MergeState, controller: str, P: Params) -> Plan:
    """The controller's decision for ``state.R``: the zone coordinator
    (``strategies.zone.coordinate``, as in the experiment) with R the one ramp vehicle."""
    from mergeproof.strategies.arith import Undefined
    from mergeproof.strategies.zone import Zone, coordinate

    try:
        zone = Zone((state.R,), state.outer, state.inner, state.committed, state.fixed)
        return coordinate(zone, controller, P, FLOAT)[0]
    except Undefined as exc:
        # A formula undefined in this state (e.g. R at rest) is no decision: R is held
        # and asked again later, the run ends in a non-safe verdict, it does not crash.
        return Plan(controller, (), False, note=f"controller undefined: {exc}")


def check_controller(controller: str) -> None:
    """``ValueError`` (``interface.ControllerError``) unless ``controller`` is one a replay
    can run: ``none``, a built-in id or ``package.module:attr``."""
    if controller != NONE:
        resolve(controller)


def run_scenario(
    session: Session, scn: Scenario, controller: str, plan_override: Plan | None = None,
    observe: Observer | None = None, guard: bool = False,
) -> dict[str, Any]:
    """Replay ``scn`` under ``controller`` in ``session``; ``plan_override`` (tests)
    replaces the controller's first decision (no re-plans follow it); ``observe``
    (tests) sees every step."""
    check_controller(controller)
    P = scn.world()
    geo = geometry(P)
    routes = session.workdir() / "scenario.rou.xml"
    routes.write_text(routes_xml(scn, P, geo), encoding="utf-8")
    session.load(sumo_options(build_network(P), routes, P))
    return _Run(scn, controller, P, geo, plan_override, observe, guard).go()


class _Run:
    """The state of one run in progress: the plan in force (its tracks), its lane changes
    requested but not confirmed, when it hands its vehicles back, when to ask again."""

    def __init__(self, scn: Scenario, controller: str, P: Params, geo: Geometry,
                 plan_override: Plan | None, observe: Observer | None, guard: bool = False) -> None:
        import libsumo

        self.scn, self.controller, self.P, self.geo = scn, controller, P, geo
        self.plan_override, self.observe = plan_override, observe
        self.veh_api = libsumo.vehicle
        self.dt = float(P.step)
        self.v_max = float_at_most(P.v_max)
        self.vtypes = {v.id: v.type for v in scn.vehicles}
        lengths = {v.id: float(P.types[v.type].length) for v in scn.vehicles}
        self.m = Metrics(
            s_safe=float(P.S_safe),
            dt=self.dt,
            lane_map={lid: (LANES.index(lane), off) for lid, (lane, off) in geo.lane_offsets().items()},
            lengths=lengths,
            brake_dv={v.id: -(float(P.types[v.type].decel) + 1e-6) * self.dt for v in scn.vehicles},
            target=scn.target,
        )
        self.scripts = Scripts(scn, geo, self.m.lane_map, self.dt, self.v_max)
        # Ref-12: reference runs under the proved shield (paper follows its plans blind,
        # as printed; so does a test's override unless ``guard``): a controller's ``shield``.
        self.shield: Shield | None = None
        if controller != NONE and resolve(controller).shield and (plan_override is None or guard):
            self.shield = Shield(P, self.vtypes, lengths, self.dt)
        self.k_end = round(scn.horizon / self.dt)
        self.res: Results = {}
        self.path: list[str] = []
        self.named: list[tuple[str, ...]] = []  # what ``path`` names, once per run of equal ones
        self.taken: list[dict[str, Any]] = []  # SPEC §5 ``decisions``: every decision, in order
        self.told: list[dict[str, Any]] = []  # what each of them said beyond its path (not SPEC)
        self.tracks: dict[str, Track] = {}
        self.replan_at: float | None = None
        self.pending: list[Track] = []  # lane changes requested, not yet confirmed
        self.k_release = self.k_end + 1  # the step at which the plan hands its vehicles back
        self.keep_lane = False  # R is to be asked again: SUMO must not merge it on its own

    def state_now(self) -> list[Vehicle]:
        """Every vehicle at the last step, in SPEC coordinates."""
        out = []
        for vid, r in self.res.items():
            lane, x = self.geo.from_sumo(r[LANE], r[POS])
            out.append(Vehicle(vid, self.vtypes[vid], lane, x, r[SPEED]))
        return out

    def state_for_controller(self) -> MergeState:
        """The state handed to the controller now; scripted vehicles are ``fixed``."""
        return merge_state(self.scn.target, self.state_now(), self.P, self.scripts.ids)

    def release(self, ids: set[str]) -> None:
        """``ids`` leave the plan: under the shield they are let go only where the
        hand-back condition holds (``Shield.before_step``), else at once."""
        if self.shield is not None:
            self.shield.hand_back(sorted(ids))
        else:
            for vid in sorted(ids):
                self.to_sumo(vid)

    def to_sumo(self, vid: str) -> None:
        """Hand ``vid`` to SUMO's own driving (R keeps its lane while it is to be asked again)."""
        if vid in self.res:
            self.veh_api.setSpeed(vid, -1)
            self.veh_api.setSpeedMode(vid, SPEED_MODE_DEFAULT)
            keep = vid == self.scn.target and self.keep_lane
            self.veh_api.setLaneChangeMode(vid, LC_MODE_PLAN if keep else LC_MODE_DEFAULT)

    def adopt(self, plan: Plan, k: int) -> None:
        """Put ``plan``, decided at step ``k``, in force."""
        veh_api, target = self.veh_api, self.scn.target
        # Consecutive identical decisions (repeated fallbacks) are named once.
        if not self.named or self.named[-1] != plan.path:
            self.named.append(plan.path)
            self.path.extend(plan.path)
        t = k * self.dt
        new = tracks(plan, t, self.v_max, (k, self.k_end, self.dt))
        for vid in self.scripts.ids & new.keys():
            del new[vid]  # the script wins: a plan that includes a scripted vehicle (paper) cannot move it
        fallback = (not plan.feasible) or plan.path == ("fallback",)
        self.keep_lane = fallback
        self.release(self.tracks.keys() - new.keys())
        for vid in new.keys() - self.tracks.keys():
            veh_api.setSpeedMode(vid, SPEED_MODE_PLAN)
            veh_api.setLaneChangeMode(vid, LC_MODE_PLAN)
        if self.shield is not None:
            self.shield.planned(list(new))
        self.tracks = new
        self.pending = []
        # The plan holds its vehicles until t_merge + plan_hold (what the proofs cover).
        self.k_release = self.k_end + 1
        if plan.merge_time is not None and new:
            hold = float(plan.merge_time) + float(self.P.plan_hold)
            self.k_release = k + math.ceil(hold / self.dt - 1e-9)
        held = self.shield is not None and target in self.shield.held
        if target not in self.tracks and target in self.res and not held:
            # R must not merge while the decision is infeasible, even when the plan
            # gives it no trajectory: SUMO drives it, but keeps it on its lane (a held R
            # keeps its lane anyway until the shield lets it go, ``to_sumo``).
            veh_api.setLaneChangeMode(target, LC_MODE_PLAN if fallback else LC_MODE_DEFAULT)
        self.replan_at = t + REPLAN_PERIOD if fallback and self.plan_override is None else None

    def decide_now(self, k: int) -> Plan:
        """The controller's decision on the state at step ``k`` (``plan_override`` at
        k = 0 stands in for it), logged with whether that state is in the proofs' domain."""
        state = self.state_for_controller()
        if k == 0 and self.plan_override is not None:
            plan = self.plan_override
        else:
            plan = decide(state, self.controller, self.P)
        self.taken.append({"t": rounded(k * self.dt), "vehicle": self.scn.target, "path": list(plan.path),
                           "in_domain": in_domain(state, self.P)})
        merge = None if plan.merge_time is None else rounded(k * self.dt + float(plan.merge_time))
        self.told.append({"feasible": plan.feasible, "coop": plan.coop, "merge_time": merge,
                          "note": plan.note})
        return plan

    def abort(self, k: int) -> None:
        """The shield handed the plan back in the state of step k − 1: nothing else of it
        is carried out, its vehicles leave it under the shield's hand-back condition; R
        does not merge on it and is asked again (counted as a fallback)."""
        self.tracks, self.pending, self.k_release = {}, [], self.k_end + 1
        self.named.append(("fallback",))
        self.path.append("fallback")
        r = self.res.get(self.scn.target)
        if r is not None and self.m.lane_map[r[LANE]][0] == 0:
            self.keep_lane = True
            self.veh_api.setLaneChangeMode(self.scn.target, LC_MODE_PLAN)
            self.replan_at = (k - 1) * self.dt + REPLAN_PERIOD

    def shield_step(self, k: int) -> None:
        """The shield's orders for the move to step k, carried out before the plan's."""
        assert self.shield is not None
        orders = self.shield.before_step(k, self.res, self.m.rows, self.tracks)
        if orders.handback:
            self.abort(k)
        for vid in orders.release:
            self.to_sumo(vid)
        for vid, v in orders.brake.items():
            self.veh_api.setSpeed(vid, v)

    def go(self) -> dict[str, Any]:
        """Run to the horizon; the ``mergeproof.replay/1`` result."""
        import libsumo

        scn, m, geo, veh_api, dt, shield = self.scn, self.m, self.geo, self.veh_api, self.dt, self.shield
        # The first step inserts every vehicle (depart 0) without moving it: that
        # state is scenario time 0.
        libsumo.simulationStep()
        for vid in veh_api.getIDList():
            veh_api.subscribe(vid, SUBSCRIBED)
        self.res = veh_api.getAllSubscriptionResults()
        check_insertion(scn, geo, self.res)
        if self.controller != NONE:
            self.adopt(self.decide_now(0), 0)

        m.measure(0, 0.0, self.res, self.tracks)
        scripts, observe = self.scripts, self.observe
        if observe is not None:
            observe(0.0, self.res)
        step, get_collisions = libsumo.simulationStep, libsumo.simulation.getCollisions
        get_all, set_speed, measure = veh_api.getAllSubscriptionResults, veh_api.setSpeed, m.measure
        for k in range(1, self.k_end + 1):
            t = k * dt
            res = self.res
            if k == self.k_release:
                self.release(set(self.tracks))
                self.tracks = {}
            if shield is not None and (self.tracks or shield.held):
                self.shield_step(k)
            for tr in self.tracks.values():
                # A commanded speed persists in SUMO, so an unchanged one (constant
                # pieces) is not sent again.
                v_cmd = tr.pv[k - tr.k0]
                if v_cmd != tr.last_cmd and tr.id in res:
                    set_speed(tr.id, v_cmd)
                    tr.last_cmd = v_cmd
                if k >= tr.k_switch and not tr.requested and tr.id in res:
                    # Lane changes happen after the move in SUMO's step: request one
                    # step early so the vehicle is in the new lane at the first step
                    # time >= the planned instant, on the edge it will be on by then.
                    lane_id, _ = geo.to_sumo(tr.to_lane or tr.lane, tr.px[k - tr.k0])
                    veh_api.changeLane(tr.id, int(lane_id.rpartition("_")[2]), 0.0)
                    tr.requested = True
                    self.pending.append(tr)
            if scripts:
                scripts.before_step(veh_api, k, res)
            step()
            res = self.res = get_all()
            if scripts:
                scripts.after_step(veh_api, res)
            if self.pending:
                for tr in self.pending:
                    if tr.id in res:
                        complete_lane_change(veh_api, geo, m.lane_map, tr, res[tr.id])
                self.pending = [tr for tr in self.pending if not tr.changed]
            collisions = get_collisions()
            if collisions:
                m.collide(t, collisions, geo)
            measure(k, t, res, self.tracks)
            if observe is not None:
                observe(t, res)
            if self.replan_at is not None and t + EPS_T >= self.replan_at:
                r = res.get(scn.target)
                if r is None or m.lane_map[r[LANE]][0] != 0:
                    self.replan_at = None  # R is gone or on the mainline: nothing left to decide
                else:
                    self.adopt(self.decide_now(k), k)
        m.finish()
        out = result(scn, self.controller, self.path, m, self.taken, shield.log if shield else [])
        out["explain"] = explain(m, self.told)
        return out
