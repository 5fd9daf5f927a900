"""The ``preemptive`` strategy inside one running simulation: SUMO actuation of the plans,
the proved shield at every step, hand-backs and releases, the ramp's decision order.

Every step, before SUMO moves (``before_step``), on the last step's observations:

1. each planned lane change due now passes ``Shield.change_block`` or is not made, and its
   plan is handed back;
2. every vehicle under a plan is monitored against every vehicle ahead in its lane (and,
   for the step of a change, in the target lane; a mover counts for its new followers):
   ``command_lane`` with the acceleration it is about to hold.  A braking answer is the
   response: it brakes at b_f for the step and its plan is handed back;
3. a handed-back or released vehicle leaves the shield only in Inv with everyone ahead
   (``release``: a mainline vehicle to SUMO's own driving, a ramp vehicle to ``fallback``);
   otherwise it stays under the shield, braking at b_f, and is released at the first step
   that finds it in Inv (``braking``).

Inside the zone no vehicle changes lanes on its own (``bookkeeping.hold_lanes``): the
lane changes there are the plans'.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from mergeproof.scenarios.experiment.bookkeeping import (
    decide_ramp,
    hold_lanes,
    merged,
    relax,
    relax_behind,
    relax_gaps,
)
from mergeproof.scenarios.experiment.observe import LaneMap, LaneRows, lanes, position
from mergeproof.scenarios.experiment.shielding import Move, Shield
from mergeproof.scenarios.experiment.stats import ControlStats
from mergeproof.scenarios.experiment.waiting import step as wait_step
from mergeproof.scenarios.experiment.waiting import wait
from mergeproof.scenarios.network import Geometry, float_at_most
from mergeproof.scenarios.replay import LC_MODE_DEFAULT, LC_MODE_PLAN, SPEED_MODE_DEFAULT, SPEED_MODE_PLAN
from mergeproof.scenarios.replay_sumo import LANE, POS, SPEED, Results
from mergeproof.scenarios.replay_tracks import Track, complete_lane_change, tracks
from mergeproof.strategies.arith import FLOAT
from mergeproof.strategies.controllers import resolve
from mergeproof.strategies.params import Params
from mergeproof.strategies.plan import LANES, Plan


@dataclass
class Active:
    """An adopted plan while its vehicles follow it."""

    target: str
    plan: Plan
    ids: set[str]  # vehicles it still controls
    t_dec: float
    release_at: float  # ``strategies.zone.release`` after t_dec


class Preemptive:
    """The ``preemptive`` strategy in one run (module docstrings here and of the package)."""

    def __init__(self, P: Params, geo: Geometry, vtypes: dict[str, str], lane_map: LaneMap,
                 controller: str = "reference") -> None:
        self.P, self.geo, self.vtypes, self.lane_map = P, geo, vtypes, lane_map
        self.controller = resolve(controller)  # the one that plans (``decide.round_of``), resolved once
        self.v_max, self.dt, self.S = float_at_most(P.v_max), float(P.step), float(P.S_safe)
        self.length = {k: float(v.length) for k, v in P.types.items()}
        self.decel = {k: float(v.decel) for k, v in P.types.items()}
        self.accel = {k: float(v.accel) for k, v in P.types.items()}
        self.tau, self.min_gap = float(P.idm_tau), float(P.idm_min_gap)
        self.shield = Shield(P, vtypes)
        self.tracks: dict[str, Track] = {}
        self.owner: dict[str, Active] = {}
        self.active: list[Active] = []
        self.braking: set[str] = set()  # out of every plan, braking under the shield until in Inv
        self.rows: LaneRows = [[], [], []]  # the last step's vehicles per lane (``after_step``)
        self.next_ask: dict[str, float] = {}
        self.waiting: set[str] = set()  # ramp vehicles in no plan: they follow ``fallback``
        self.had_fallback: set[str] = set()
        self.merging: dict[str, str] = {}  # ramp vehicle under a plan -> its case path
        self.ramp_ids: set[str] = set()  # ramp vehicles not yet merged
        self.relax: dict[str, tuple[float, float, float]] = {}  # vid -> (t0, tau0, minGap0)
        self.held: set[str] = set()  # kept in their lanes by the roadside unit (``hold_lanes``)
        self.lane_of: dict[str, int] = {}  # the mainline lane of each held vehicle at the last step
        self.stats = ControlStats()
        self.domain_time = 0.0  # s spent in ``in_domain`` (not part of the deterministic summary)

    def where(self, res: Results, vid: str) -> tuple[int, float]:
        return position(res, self.lane_map, vid)

    def where_speed(self, res: Results, vid: str) -> tuple[float, float]:
        """(x, v) of ``vid``."""
        return self.where(res, vid)[1], res[vid][SPEED]

    def clamp_accel(self, vid: str, a: float) -> float:
        """Into [−b, A] of ``vid``'s type: a plan's per-step samples can leave it by rounding."""
        vt = self.vtypes[vid]
        return max(-self.decel[vt], min(self.accel[vt], a))

    def classify(self, a: str, b: str) -> dict[str, Any]:
        """Who was under control when ``a`` and ``b`` touched: ``same_plan`` (the plan
        itself is unsafe), ``two_plans``, ``plan_vs_free`` (one planned, one not),
        ``shield`` (one braking under the shield), ``waiting`` (a ramp vehicle following
        ``fallback``), ``free``."""
        oa, ob = self.owner.get(a), self.owner.get(b)
        ga, gb = a in self.waiting, b in self.waiting
        if oa is not None and oa is ob:
            kind = "same_plan"
        elif oa is not None and ob is not None:
            kind = "two_plans"
        elif oa is not None or ob is not None:
            kind = "plan_vs_free"
        elif a in self.braking or b in self.braking:
            kind = "shield"
        elif ga or gb:
            kind = "waiting"
        else:
            kind = "free"
        plans = [None if o is None else {"R": o.target, "t_dec": round(o.t_dec, 1)} for o in (oa, ob)]
        return {"kind": kind, "collider_plan": plans[0], "victim_plan": plans[1]}

    def departed(self, veh_api: Any, vid: str) -> None:
        """Every vehicle is held in its lane from its departure (``bookkeeping.hold_lanes``)."""
        veh_api.setLaneChangeMode(vid, LC_MODE_PLAN)
        self.held.add(vid)
        if vid.startswith("r"):
            self.ramp_ids.add(vid)

    # -- before every step: the shield ----------------------------------------------------

    def before_step(self, veh_api: Any, k: int, res: Results) -> None:
        rows, sh, st, dt = self.rows, self.shield, self.stats, self.dt
        t = k * dt
        planned: dict[str, tuple[float, float]] = {}  # vid -> (planned speed, its acceleration)
        for vid, tr in self.tracks.items():
            if vid in res:
                v_next = tr.pv[min(k - tr.k0, len(tr.pv) - 1)]
                planned[vid] = (v_next, self.clamp_accel(vid, (v_next - res[vid][SPEED]) / dt))
        back: dict[int, Active] = {}
        braked: set[str] = set()  # braking answers of this step
        moves: list[Move] = []
        under = self.owner.keys() | self.braking
        for vid in planned:
            tr = self.tracks[vid]
            if tr.lane_change is None or tr.requested or k < tr.k_switch:
                continue
            li, x = self.where(res, vid)
            m = Move(vid, self.vtypes[vid], x, res[vid][SPEED], tr.li_to)
            why = sh.change_block(rows, res, m, planned[vid][1], under)
            if why is None:
                moves.append(m)
            else:
                st.intervene(why)
                back[id(self.owner[vid])] = self.owner[vid]
        mine = {m.vid: m for m in moves}
        entering = tuple(moves)
        commands: dict[str, float] = {}
        for vid, (v_next, a) in planned.items():
            if id(self.owner[vid]) in back:
                continue
            li, x = self.where(res, vid)
            ahead = sh.ahead(rows, res, li, x, vid, entering)
            if vid in mine:  # for the step of its change it is in both lanes
                ahead += sh.ahead(rows, res, mine[vid].to, x, vid)
            a_sh, why = sh.command(vid, res[vid][SPEED], ahead, a)
            if why is None:
                commands[vid] = v_next if a_sh == (v_next - res[vid][SPEED]) / dt else \
                    res[vid][SPEED] + a_sh * dt
            else:
                st.intervene(why)
                braked.add(vid)
                back[id(self.owner[vid])] = self.owner[vid]
        for act in back.values():
            st.handed_back += 1
            self.end_plan(veh_api, act, res, t, braked)
        for vid, v_cmd in commands.items():
            tr = self.tracks.get(vid)
            if tr is not None and v_cmd != tr.last_cmd:
                veh_api.setSpeed(vid, v_cmd)
                tr.last_cmd = v_cmd
        for m in moves:
            tr = self.tracks.get(m.vid)
            if tr is None:
                continue  # its plan was handed back in this step: the change is not made
            r = res[m.vid]
            lane_id, _ = self.geo.to_sumo(LANES[m.to], r[POS] + self.lane_map[r[LANE]][1])
            veh_api.changeLane(m.vid, int(lane_id.rpartition("_")[2]), 0.0)
            tr.requested = True
            self.relax_new_follower(veh_api, m, res, t, under)
        self.shield_brakes(veh_api, res, t, braked)

    def relax_new_follower(self, veh_api: Any, m: Move, res: Results, t: float, under: set[str]) -> None:
        """The nearest vehicle behind ``m``'s mover in its target lane, if it is on no plan
        and not under the shield, gets a τ and minGap that fit its gap to the mover
        (``bookkeeping.relax_behind``)."""
        row = self.rows[m.to]
        behind = [(x, vid) for x, vid in row if x < m.x and vid != m.vid]
        if not behind:
            return
        x_f, f = behind[-1]
        if f not in under and f not in self.relax:
            relax_behind(self, veh_api, f, m.vid, m.x - self.length[m.vtype] - x_f, res, t)

    def shield_brakes(self, veh_api: Any, res: Results, t: float, braked: set[str]) -> None:
        """Vehicles under the shield out of every plan: released in Inv, else braking at b_f
        for the step (those with a braking answer now brake in any case)."""
        for vid in sorted(self.braking):
            if vid not in res:
                self.braking.discard(vid)
                continue
            v = res[vid][SPEED]
            if vid not in braked:
                li, x = self.where(res, vid)
                if self.shield.release_ok(vid, v, self.shield.ahead(self.rows, res, li, x, vid)):
                    self.braking.discard(vid)
                    self.release(veh_api, vid, res, t)
                    continue
            veh_api.setSpeed(vid, max(0.0, v - self.decel[self.vtypes[vid]] * self.dt))
            self.stats.shield_brake_steps += 1

    # -- plans ending: hand-back and release ------------------------------------------------

    def end_plan(self, veh_api: Any, act: Active, res: Results, t: float,
                 braked: set[str] | frozenset[str] = frozenset(), normal: bool = False) -> None:
        """``act`` gives up its vehicles: each returns to SUMO's own driving if it is in Inv
        with everyone ahead, else it stays under the shield, braking (``release_held`` when
        the plan ended normally).  A ramp vehicle still on the ramp is asked again at once."""
        if act in self.active:
            self.active.remove(act)
        for vid in sorted(act.ids):
            if self.owner.get(vid) is not act:
                continue
            tr = self.tracks.pop(vid, None)
            del self.owner[vid]
            if vid not in res:
                continue
            li, x = self.where(res, vid)
            if normal and tr is not None and tr.to_lane is not None and LANES[li] != tr.to_lane:
                self.stats.lane_failures += 1
                if len(self.stats.failures) < 20:
                    self.stats.failures.append({"time": round(t, 1), "vehicle": vid, "what": "lane change"})
            if vid == act.target and li == 0:
                self.merging.pop(vid, None)
                self.next_ask[vid] = t  # asked again at once
            ok = vid not in braked and self.shield.release_ok(
                vid, res[vid][SPEED], self.shield.ahead(self.rows, res, li, x, vid))
            if ok:
                self.release(veh_api, vid, res, t)
            else:
                if normal:
                    self.stats.intervene("release_held")
                self.braking.add(vid)
        act.ids.clear()

    def release(self, veh_api: Any, vid: str, res: Results, t: float) -> None:
        """``vid`` leaves its plan or the shield: a mainline vehicle to SUMO's own driving,
        a ramp vehicle to ``fallback`` from this step on (``waiting``, until its next
        decision) — under IDM one braked at 5.5 m/s² for the lane end 16 m ahead after
        a merge refused at 11 m/s, and others up to 9 m/s² behind a ramp vehicle stopping."""
        li, x = self.where(res, vid)
        if li != 0:
            self.to_sumo(veh_api, vid, res, t)
            return
        veh_api.setSpeedMode(vid, SPEED_MODE_DEFAULT)
        self.waiting.add(vid)
        wait_step(self, veh_api, vid, x, res, self.rows)

    def to_sumo(self, veh_api: Any, vid: str, res: Results, t: float) -> None:
        """Hand mainline vehicle ``vid`` back to SUMO's own driving (IDM + LC2013)."""
        veh_api.setSpeed(vid, -1)
        veh_api.setSpeedMode(vid, SPEED_MODE_DEFAULT)
        relax(self, veh_api, vid, res, t)
        if vid not in self.held:
            veh_api.setLaneChangeMode(vid, LC_MODE_DEFAULT)

    def adopt(self, veh_api: Any, p: Plan, R: str, t: float, k: int, release_at: float) -> Active:
        """Put ``p``'s vehicles under it until ``release_at``."""
        new = tracks(p, t, self.v_max, (k, math.ceil(release_at / self.dt) + 2, self.dt))
        act = Active(R, p, set(new), t, release_at)
        for vid, tr in new.items():
            tr.k0 = k  # sample index 0 is the decision step
            self.tracks[vid] = tr
            self.owner[vid] = act
            self.braking.discard(vid)
            veh_api.setSpeedMode(vid, SPEED_MODE_PLAN)
            veh_api.setLaneChangeMode(vid, LC_MODE_PLAN)
        self.active.append(act)
        self.waiting.discard(R)
        self.merging[R] = "/".join(p.path)
        return act

    def keeps_speed(self, pl: Plan, R: str) -> bool:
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

    # -- after every step -----------------------------------------------------------------

    def after_step(self, veh_api: Any, k: int, res: Results) -> None:
        t = k * self.dt
        gone = []
        for vid, tr in self.tracks.items():
            r = res.get(vid)
            if r is None:
                gone.append(vid)  # left the network: no plan controls it any more
                continue
            if tr.requested and not tr.changed:
                complete_lane_change(veh_api, self.geo, self.lane_map, tr, r)
            d = abs(self.where(res, vid)[1] - tr.px[min(k - tr.k0, len(tr.px) - 1)])
            self.stats.max_divergence_m = max(self.stats.max_divergence_m, d)
        for vid in gone:
            del self.tracks[vid]
            act = self.owner.pop(vid, None)
            if act is not None:
                act.ids.discard(vid)
        self.rows = rows = lanes(res, self.lane_map)
        for act in [a for a in self.active if t + 1e-9 >= a.release_at or not a.ids]:
            self.end_plan(veh_api, act, res, t, normal=True)
        merged(self, veh_api, res, rows)
        hold_lanes(self, veh_api, rows)
        decide_ramp(self, veh_api, t, k, res, rows)
        wait(self, veh_api, res, rows)
        relax_gaps(self, veh_api, t, k, res, rows)
