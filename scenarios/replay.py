"""Replay of scenarios in SUMO through libsumo (SPEC §5, ``mergeproof.replay/1``).

One libsumo process serves every scenario: it is started once and ``load``-ed anew
for each run.  Planned vehicles follow their plan exactly (speed mode 32, lane-change
mode 0, ``setSpeed`` to the planned speed at the end of each step: with the ballistic
update that reproduces piecewise-constant acceleration); every other vehicle is IDM +
LC2013.  All measurements are in SPEC coordinates per logical lane, so pairs that span
the ramp / acceleration / mainline edges are measured like any other.
"""

from __future__ import annotations

import math
import shutil
import tempfile
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any
from xml.sax.saxutils import quoteattr

from scenarios.network import Geometry, build_network, geometry
from scenarios.scenario import Scenario
from strategies.arith import FLOAT
from strategies.params import DEFAULT, Params
from strategies.plan import LANES, Plan
from strategies.safety import recoverable
from strategies.state import MergeState, Vehicle

FORMAT = "mergeproof.replay/1"
CONTROLLERS = ("paper", "reference", "none")
SEED = 42
REPLAN_PERIOD = 1.0  # s between re-plans while the controller answers "fallback"
DIVERGENCE_LIMIT = 0.05  # m, SPEC §5 verdict "diverged"
EPS_T = 1e-9
# Emergency decelerations (m/s²): Table 1 gives only the comfort decel.  SUMO's vClass
# defaults (passenger 9, truck 7) let uncontrolled IDM traffic brake harder than its
# comfort limit to avoid contact, which the replay then reports as emergency braking
# instead of hiding it in a collision.
EMERGENCY_DECEL = {"CAV": 9.0, "CAT": 7.0}
VCLASS = {"CAV": "passenger", "CAT": "truck"}
SPEED_MODE_PLAN = 32  # all checks off, so the plan, not SUMO, decides the motion
SPEED_MODE_DEFAULT = 31
LC_MODE_PLAN = 0
LC_MODE_DEFAULT = 1621

# libsumo variable ids (libsumo.constants), fixed by the TraCI protocol; importing
# libsumo at module import would repoint SUMO_HOME before netconvert is located.
_SPEED, _LANE, _POS = 0x40, 0x51, 0x56
_SUBSCRIBED = (_LANE, _POS, _SPEED)

ProgressFn = Callable[[int, int, str, dict[str, Any]], None]


def _r(x: float | None) -> float | None:
    # Rounded for byte-identical output; "+ 0.0" turns -0.0 into 0.0.
    return None if x is None else round(float(x), 4) + 0.0


def sumo_options(net: Path, routes: Path, P: Params) -> list[str]:
    return [
        "-n", str(net),
        "-r", str(routes),
        "--step-length", repr(float(P.step)),
        "--step-method.ballistic", "true",
        "--collision.mingap-factor", "0",
        "--collision.action", "warn",
        "--collision.check-junctions", "true",
        # A vehicle held at the dead end of the acceleration lane must stay visible.
        "--time-to-teleport", "-1",
        # Scenario speeds may exceed the ramp limit; SUMO otherwise refuses the departure.
        "--ignore-route-errors", "true",
        "--no-step-log", "true",
        "--no-warnings", "true",
        "--duration-log.disable", "true",
        "--seed", str(SEED),
    ]  # fmt: skip


def routes_xml(scn: Scenario, P: Params, geo: Geometry) -> str:
    """vTypes (Table 1) and every scenario vehicle departing at t = 0 at its exact state."""
    lines = ["<routes>"]
    for name, vt in P.types.items():
        lines.append(
            f'    <vType id="{name}" vClass="{VCLASS.get(name, "passenger")}" length="{float(vt.length)!r}" '
            f'accel="{float(vt.accel)!r}" decel="{float(vt.decel)!r}" '
            f'emergencyDecel="{EMERGENCY_DECEL.get(name, 9.0)!r}" maxSpeed="{float(P.v_max)!r}" '
            f'speedFactor="1" speedDev="0" carFollowModel="IDM" minGap="{float(P.idm_min_gap)!r}" '
            f'tau="{float(P.idm_tau)!r}" laneChangeModel="LC2013" lcStrategic="{float(P.lc_strategic)!r}" '
            f'lcCooperative="{float(P.lc_cooperative)!r}" lcSpeedGain="{float(P.lc_speed_gain)!r}" '
            f'collisionMinGapFactor="0"/>'
        )
    for veh in scn.vehicles:
        lane_id, pos = geo.to_sumo(veh.lane, veh.x)
        index = lane_id.rpartition("_")[2]
        edges = " ".join(geo.route(veh.lane, veh.x))
        lines.append(
            f'    <vehicle id={quoteattr(veh.id)} type="{veh.type}" depart="0" departLane="{index}" '
            f'departPos="{pos!r}" departSpeed="{float(veh.v)!r}" insertionChecks="none">'
            f'<route edges="{edges}"/></vehicle>'
        )
    lines.append("</routes>")
    return "\n".join(lines) + "\n"


def merge_state(target: str, vehicles: list[Vehicle], P: Params) -> MergeState:
    """R and the mainline vehicles by lane (the heavy-flow switch is part of the case logic)."""
    R = next(v for v in vehicles if v.id == target)
    outer = tuple(v for v in vehicles if v.lane == "outer")
    inner = tuple(v for v in vehicles if v.lane == "inner")
    return MergeState(R=R, outer=outer, inner=inner)


@dataclass
class _Track:
    """One planned vehicle's clamped motion, evaluated fast in floats."""

    id: str
    t_dec: float  # scenario time of the decision the plan counts from
    starts: list[float]
    xs: list[float]
    vs: list[float]
    accs: list[float]
    lane: str
    to_lane: str | None
    lane_change: float | None  # scenario time
    requested: bool = False
    changed: bool = False
    last_cmd: float | None = None
    # Per-step samples from step ``k0`` on (``sample``): the replay's inner loop then
    # indexes lists instead of evaluating pieces.
    k0: int = 0
    px: list[float] = field(default_factory=list)
    pv: list[float] = field(default_factory=list)
    li_from: int = 0
    li_to: int = 0
    k_switch: int = 1 << 62  # first step index on ``to_lane`` (never: no lane change; NEVER)

    def sample(self, k0: int, k_end: int, dt: float) -> None:
        """Planned position and commanded speed (>= 0: a negative speed would hand
        control back to SUMO) at every step time k * dt, k0 <= k <= k_end."""
        import numpy as np

        t = np.arange(k0, k_end + 1) * dt
        rel = t - self.t_dec
        i = np.maximum(np.searchsorted(np.asarray(self.starts), rel + EPS_T, side="right") - 1, 0)
        tau = rel - np.asarray(self.starts)[i]
        v0, a = np.asarray(self.vs)[i], np.asarray(self.accs)[i]
        self.k0 = k0
        self.px = (np.asarray(self.xs)[i] + v0 * tau + 0.5 * a * tau * tau).tolist()
        self.pv = np.maximum(v0 + a * tau, 0.0).tolist()
        self.li_from = LANES.index(self.lane)
        self.li_to = self.li_from if self.to_lane is None else LANES.index(self.to_lane)
        if self.lane_change is not None and self.to_lane is not None:
            self.k_switch = max(k0, math.ceil((self.lane_change - EPS_T) / dt))


def _tracks(
    plan: Plan, t_dec: float, v_max: float, steps: tuple[int, int, float] | None = None
) -> dict[str, _Track]:
    """Tracks of the planned vehicles; ``steps`` = (k0, k_end, dt) also samples them
    at every step in [k0, k_end] (``_Track.sample``)."""
    out: dict[str, _Track] = {}
    for vp in plan.vehicles:
        pieces = vp.traj.clamped(FLOAT, v_max).pieces(FLOAT)
        lc = None if vp.lane_change is None else t_dec + float(vp.lane_change)
        out[vp.id] = _Track(
            id=vp.id,
            t_dec=t_dec,
            starts=[float(p.t0) for p in pieces],
            xs=[float(p.x) for p in pieces],
            vs=[float(p.v) for p in pieces],
            accs=[float(p.a) for p in pieces],
            lane=vp.lane,
            to_lane=vp.to_lane,
            lane_change=lc,
        )
        if steps is not None:
            out[vp.id].sample(*steps)
    return out


@dataclass
class _Metrics:
    """Everything measured during one run, updated once per step.

    The step work is the replay's overhead over bare SUMO stepping, so it works on
    plain dicts and tuples: lane id -> (logical lane, x offset) is precomputed, the
    acceleration is the speed change over the step (exact under the ballistic update,
    and it also shows the instant stop at the acceleration lane's dead end, for which
    SUMO reports no acceleration).
    """

    s_safe: float
    dt: float
    lane_map: dict[str, tuple[int, float]]
    lengths: dict[str, float]
    brake_dv: dict[str, float]  # speed change per step beyond the comfort decel
    target: str
    P: Params = DEFAULT
    decel: dict[str, float] = field(default_factory=dict)  # comfortable, Table 1
    rows: tuple[list[tuple[float, str]], ...] = ((), (), ())  # type: ignore[assignment]
    prev_v: dict[str, float] = field(default_factory=dict)
    min_gap: tuple[float, float, str, str] | None = None
    open_viol: dict[tuple[str, str], list[Any]] = field(default_factory=dict)
    violations: list[dict[str, Any]] = field(default_factory=list)
    collisions: list[dict[str, Any]] = field(default_factory=list)
    seen_collisions: set[frozenset[str]] = field(default_factory=set)
    braking: dict[str, list[float]] = field(default_factory=dict)
    divergence: float = 0.0
    lane_failures: set[str] = field(default_factory=set)
    merge: tuple[float, float] | None = None
    lane_of: dict[str, int] = field(default_factory=dict)  # logical lane index at the last step
    moved: list[str] = field(default_factory=list)  # vehicles outside the plan that changed lanes in it

    def measure(self, k: int, t: float, res: dict[str, dict[int, Any]], tracks: dict[str, _Track]) -> None:
        # One pass, locals and literal keys: this loop is most of the replay's
        # per-step cost over bare SUMO stepping.
        lane_map, brake_dv, prev_v, lane_of = self.lane_map, self.brake_dv, self.prev_v, self.lane_of
        moved = self.moved = []
        LANE, POS, SPEED = _LANE, _POS, _SPEED  # noqa: N806
        rows: tuple[list[tuple[float, str]], ...] = ([], [], [])
        div = self.divergence
        for vid, r in res.items():
            li, off = lane_map[r[LANE]]
            x = r[POS] + off
            rows[li].append((x, vid))
            v = r[SPEED]
            pv = prev_v.get(vid)
            if pv is not None and v - pv < brake_dv[vid]:
                self._brake(vid, t, (pv - v) / self.dt)
            prev_v[vid] = v
            tr = tracks.get(vid)
            if lane_of.get(vid, li) != li and tr is None:
                moved.append(vid)
            lane_of[vid] = li
            if tr is not None:
                d = x - tr.px[k - tr.k0]
                if d > div or -d > div:
                    div = abs(d)
                # At the decision instant itself a lane change cannot have happened yet.
                if li != (tr.li_to if k >= tr.k_switch else tr.li_from) and k > tr.k0:
                    self.lane_failures.add(vid)
        self.divergence = div
        if self.merge is None:
            r = res.get(self.target)
            if r is not None:
                li, off = lane_map[r[LANE]]
                if li == 1:
                    self.merge = (t, r[POS] + off)
        self._gaps(t, rows)
        self.rows = rows

    def unsafe_leader(self, tracks: dict[str, _Track], res: dict[str, dict[int, Any]]) -> str | None:
        """The runtime monitor of ``reference``'s assumption (the proofs' domain): traffic
        outside a plan keeps its speed.  A planned vehicle follows its plan blind, so as
        soon as the leader it has in its lane is *not* in the plan and the planned
        vehicle could no longer keep S_safe behind it braking at its comfortable decel
        (gap − S_safe < (v_f − v_l)² / 2 b_f), the assumption has failed: the id of that
        planned follower, else None."""
        for row in self.rows:
            for (xf, f), (xl, lead) in zip(row, row[1:], strict=False):
                if f not in tracks or lead in tracks:
                    continue
                gap = xl - self.lengths[lead] - xf
                if not recoverable(FLOAT, self.P, gap, res[f][_SPEED] - res[lead][_SPEED], self.decel[f]):
                    return f
        return None

    def _unsafe_pair(self, c: str, x_c: float, v_c: float, o: str, x_o: float, v_o: float) -> bool:
        """Whether ``c`` and ``o`` side by side in one lane (front positions x, speeds v)
        break S_safe or recoverability (``strategies.safety.recoverable``), whichever of
        the two is behind."""
        lead, follow = ((o, x_o, v_o), (c, x_c, v_c)) if x_o > x_c else ((c, x_c, v_c), (o, x_o, v_o))
        gap = lead[1] - self.lengths[lead[0]] - follow[1]
        dv = follow[2] - lead[2]
        return gap < self.s_safe or not recoverable(FLOAT, self.P, gap, dv, self.decel[follow[0]])

    def intruder(self, k: int, res: dict[str, dict[int, Any]], tracks: dict[str, _Track]) -> str | None:
        """The monitor's second assumption: traffic outside a plan keeps its lane.  A vehicle
        outside the plan that changed lanes into the target lane of a planned lane change
        still to come, and that (at constant speed) would then be in the changer's way,
        invalidates the plan: its id, else None.  Checked when it moves, not when the
        changer gets there, so that R is asked again while it still can merge."""
        for vid in self.moved:
            li, v = self.lane_of[vid], res[vid][_SPEED]
            x = next(x for x, w in self.rows[li] if w == vid)
            for tr in tracks.values():
                if tr.requested or tr.li_to != li or tr.li_to == tr.li_from:
                    continue
                i = tr.k_switch - tr.k0
                ahead = (tr.k_switch - k) * self.dt
                if self._unsafe_pair(tr.id, tr.px[i], tr.pv[i], vid, x + v * ahead, v):
                    return vid
        return None

    def blocked_change(self, tr: _Track, k: int, res: dict[str, dict[int, Any]],
                       tracks: dict[str, _Track]) -> bool:
        """The monitor's gate on a planned lane change, asked one step before it is carried
        out: the plan assumed the target lane holds only what it planned for, so if a
        vehicle outside the plan is the changer's neighbour there, the change must keep
        S_safe and be recoverable on both sides, else it is not made."""
        x_c, v_c = tr.px[k - tr.k0], tr.pv[k - tr.k0]
        lead: tuple[float, str] | None = None
        follow: tuple[float, str] | None = None
        for x, vid in self.rows[tr.li_to]:  # sorted by position (``_gaps``)
            if vid == tr.id:
                continue
            if x <= x_c:
                follow = (x, vid)
            elif lead is None:
                lead = (x, vid)
        for nb in (lead, follow):
            if nb is not None and nb[1] not in tracks:
                v = res[nb[1]][_SPEED]  # outside the plan: assumed to keep its speed over the step
                if self._unsafe_pair(tr.id, x_c, v_c, nb[1], nb[0] + v * self.dt, v):
                    return True
        return False

    def _brake(self, vid: str, t: float, decel: float) -> None:
        b = self.braking.get(vid)
        if b is None:
            self.braking[vid] = [t, decel]
        elif decel > b[1]:
            b[1] = decel

    def _gaps(self, t: float, rows: tuple[list[tuple[float, str]], ...]) -> None:
        lengths, s_safe = self.lengths, self.s_safe
        best = self.min_gap[0] if self.min_gap is not None else float("inf")
        now: list[tuple[str, str]] = []
        for row in rows:
            if len(row) < 2:
                continue
            row.sort()
            xf, f = row[0]
            for xl, lead in row[1:]:
                gap = xl - lengths[lead] - xf
                if gap < best:
                    best = gap
                    self.min_gap = (gap, t, lead, f)
                if gap < s_safe:
                    key = (lead, f)
                    now.append(key)
                    ep = self.open_viol.get(key)
                    if ep is None:
                        self.open_viol[key] = [t, gap, t]
                    elif gap < ep[1]:
                        ep[1], ep[2] = gap, t
                xf, f = xl, lead
        if len(self.open_viol) > len(now):
            for key in [k for k in self.open_viol if k not in now]:
                self._close(key)

    def collide(self, t: float, collisions: Any, geo: Geometry) -> None:
        for c in collisions:
            key = frozenset((c.collider, c.victim))
            if key not in self.seen_collisions:
                self.seen_collisions.add(key)
                lane = geo.from_sumo(c.lane, c.pos)[0] if c.lane in self.lane_map else c.lane
                row = {"time": _r(t), "collider": c.collider, "victim": c.victim, "lane": lane}
                self.collisions.append(row)

    def _close(self, key: tuple[str, str]) -> None:
        t0, gmin, tmin = self.open_viol.pop(key)
        self.violations.append(
            {"time": _r(t0), "leader": key[0], "follower": key[1], "gap": _r(gmin), "min_time": _r(tmin)}
        )

    def finish(self) -> None:
        for key in sorted(self.open_viol):
            self._close(key)
        self.violations.sort(key=lambda v: (v["time"], v["leader"], v["follower"]))


class Replayer:
    """Owns the libsumo simulation: ``start`` once, then ``load`` per scenario.

    libsumo holds one simulation per process.  A second ``Replayer`` finding one
    already running reuses it (every run loads its own scenario anyway) and leaves
    closing it to whoever started it; a run after that owner closed starts anew.
    """

    def __init__(self) -> None:
        self.starts = 0
        self._owner = False
        self._tmp: Path | None = None

    def __enter__(self) -> Replayer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        import libsumo

        if self._owner and libsumo.isLoaded():
            libsumo.close()
        self._owner = False
        if self._tmp is not None:
            shutil.rmtree(self._tmp, ignore_errors=True)
            self._tmp = None

    def _load(self, options: list[str]) -> None:
        import libsumo

        if libsumo.isLoaded():
            libsumo.load(options)
        else:
            libsumo.start(["sumo", *options])
            self.starts += 1
            self._owner = True

    def run(self, scn: Scenario, controller: str, plan_override: Plan | None = None) -> dict[str, Any]:
        """Replay ``scn`` under ``controller``; ``plan_override`` (tests) replaces the
        controller's first decision (no re-plans follow it)."""
        import libsumo

        if controller not in CONTROLLERS:
            raise ValueError(f"unknown controller {controller!r} (one of {', '.join(CONTROLLERS)})")
        P = scn.world()
        geo = geometry(P)
        net = build_network(P)
        if self._tmp is None:
            self._tmp = Path(tempfile.mkdtemp(prefix="mergeproof-replay-"))
        routes = self._tmp / "scenario.rou.xml"
        routes.write_text(routes_xml(scn, P, geo), encoding="utf-8")
        self._load(sumo_options(net, routes, P))

        veh_api = libsumo.vehicle
        dt = float(P.step)
        v_max = float(P.v_max)
        vtypes = {v.id: v.type for v in scn.vehicles}
        m = _Metrics(
            s_safe=float(P.S_safe),
            dt=dt,
            lane_map={lid: (LANES.index(lane), off) for lid, (lane, off) in geo.lane_offsets().items()},
            lengths={v.id: float(P.types[v.type].length) for v in scn.vehicles},
            brake_dv={v.id: -(float(P.types[v.type].decel) + 1e-6) * dt for v in scn.vehicles},
            P=P,
            decel={v.id: float(P.types[v.type].decel) for v in scn.vehicles},
            target=scn.target,
        )

        # The first step inserts every vehicle (depart 0) without moving it: that
        # state is scenario time 0.
        libsumo.simulationStep()
        for vid in veh_api.getIDList():
            veh_api.subscribe(vid, _SUBSCRIBED)
        res = veh_api.getAllSubscriptionResults()
        _check_insertion(scn, geo, res)

        path: list[str] = []
        decisions: list[tuple[str, ...]] = []
        tracks: dict[str, _Track] = {}
        replan_at: float | None = None

        def state_now() -> list[Vehicle]:
            out = []
            for vid, r in res.items():
                lane, x = geo.from_sumo(r[_LANE], r[_POS])
                out.append(Vehicle(vid, vtypes[vid], lane, x, r[_SPEED]))
            return out

        k_end = round(scn.horizon / dt)

        pending: list[_Track] = []  # lane changes requested, not yet confirmed
        k_release = k_end + 1  # the step at which the plan hands its vehicles back
        gate_at = NEVER  # the first step at which a planned lane change is still to be gated

        def release(ids: set[str]) -> None:
            for vid in ids:
                if vid in res:  # back to SUMO's own driving
                    veh_api.setSpeed(vid, -1)
                    veh_api.setSpeedMode(vid, SPEED_MODE_DEFAULT)
                    veh_api.setLaneChangeMode(vid, LC_MODE_DEFAULT)

        def adopt(plan: Plan, k: int) -> None:
            nonlocal tracks, replan_at, pending, k_release, gate_at
            # Consecutive identical decisions (repeated fallbacks) are named once.
            if not decisions or decisions[-1] != plan.path:
                decisions.append(plan.path)
                path.extend(plan.path)
            t = k * dt
            new = _tracks(plan, t, v_max, (k, k_end, dt))
            release(tracks.keys() - new.keys())
            for vid in new.keys() - tracks.keys():
                veh_api.setSpeedMode(vid, SPEED_MODE_PLAN)
                veh_api.setLaneChangeMode(vid, LC_MODE_PLAN)
            tracks = new
            gate_at = _next_gate(new)
            pending = []
            # The plan holds its vehicles until t_merge + plan_hold (what the proofs cover).
            k_release = k_end + 1
            if plan.merge_time is not None and new:
                k_release = k + math.ceil((float(plan.merge_time) + float(P.plan_hold)) / dt - 1e-9)
            fallback = (not plan.feasible) or plan.path == ("fallback",)
            if scn.target not in tracks and scn.target in res:
                # R must not merge while the decision is infeasible, even when the plan
                # gives it no trajectory: SUMO drives it, but keeps it on its lane.
                veh_api.setLaneChangeMode(scn.target, LC_MODE_PLAN if fallback else LC_MODE_DEFAULT)
            replan_at = t + REPLAN_PERIOD if fallback and plan_override is None else None

        def abort(k: int) -> None:
            """The plan's assumption failed (Ref-12): its vehicles go back to their own
            driving before anything else of it is carried out; R does not merge on it
            and is asked again (counted as a fallback)."""
            nonlocal tracks, pending, k_release, replan_at, gate_at
            release(set(tracks))
            tracks, pending, k_release, gate_at = {}, [], k_end + 1, NEVER
            decisions.append(("fallback",))
            path.append("fallback")
            r = res.get(scn.target)
            if r is not None and m.lane_map[r[_LANE]][0] == 0:
                veh_api.setLaneChangeMode(scn.target, LC_MODE_PLAN)
                replan_at = k * dt + REPLAN_PERIOD

        # Ref-12: reference's runtime monitor (paper follows its plans blind, as printed).
        monitor = controller == "reference" and plan_override is None
        if controller != "none":
            first = plan_override if plan_override is not None else _decide(scn, state_now(), controller, P)
            adopt(first, 0)

        m.measure(0, 0.0, res, tracks)
        step, get_collisions = libsumo.simulationStep, libsumo.simulation.getCollisions
        get_all, set_speed, measure = veh_api.getAllSubscriptionResults, veh_api.setSpeed, m.measure
        for k in range(1, k_end + 1):
            t = k * dt
            if k == k_release:
                release(set(tracks))
                tracks = {}
            if monitor and tracks and k >= gate_at and any(
                k >= tr.k_switch and not tr.requested and m.blocked_change(tr, k, res, tracks)
                for tr in tracks.values()
            ):
                abort(k)
            for tr in tracks.values():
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
                    pending.append(tr)
                    gate_at = _next_gate(tracks)
            step()
            res = get_all()
            if pending:
                for tr in pending:
                    if tr.id in res:
                        _complete_lane_change(veh_api, geo, m, tr, res[tr.id])
                pending = [tr for tr in pending if not tr.changed]
            collisions = get_collisions()
            if collisions:
                m.collide(t, collisions, geo)
            measure(k, t, res, tracks)
            if monitor and tracks and (m.unsafe_leader(tracks, res) or m.intruder(k, res, tracks)):
                abort(k)
            if replan_at is not None and t + EPS_T >= replan_at:
                r = res.get(scn.target)
                if r is None or m.lane_map[r[_LANE]][0] != 0:
                    replan_at = None  # R is gone or on the mainline: nothing left to decide
                else:
                    adopt(_decide(scn, state_now(), controller, P), k)
        m.finish()
        return _result(scn, controller, path, m)


NEVER = 1 << 62


def _next_gate(tracks: dict[str, _Track]) -> int:
    """The first step at which one of ``tracks`` still has a lane change to request."""
    return min((tr.k_switch for tr in tracks.values() if not tr.requested), default=NEVER)


def _complete_lane_change(veh_api: Any, geo: Geometry, m: _Metrics, tr: _Track, r: dict[int, Any]) -> None:
    """Confirm a requested lane change, or carry it out with ``moveTo``.

    SUMO drops a ``changeLane`` request in the step in which the vehicle also crosses
    onto the next edge (p passing x = 0 or x = L_b while it changes lanes); moving it
    sideways to the same position on the target lane executes the plan exactly.
    """
    li, _ = m.lane_map[r[_LANE]]
    tr.changed = True
    if tr.to_lane is None or LANES[li] == tr.to_lane:
        return
    lane_id = geo.lane_on_edge(r[_LANE].rpartition("_")[0], tr.to_lane)
    if lane_id is None:
        return  # no such lane here (e.g. R still on the ramp edge): a lane failure
    try:
        veh_api.moveTo(tr.id, lane_id, r[_POS])
    except Exception:  # libsumo.TraCIException: left as a lane failure ("diverged")
        return
    r[_LANE] = lane_id


def _result(scn: Scenario, controller: str, path: list[str], m: _Metrics) -> dict[str, Any]:
    import libsumo

    merged = m.merge is not None
    if m.collisions:
        verdict = "collision"
    elif m.divergence > DIVERGENCE_LIMIT or m.lane_failures:
        verdict = "diverged"
    elif m.violations:
        verdict = "gap_violation"
    elif not merged:
        verdict = "no_merge"
    else:
        verdict = "safe"
    if m.min_gap is None:
        min_gap: dict[str, Any] = {"value": None, "time": None, "leader": None, "follower": None}
    else:
        g, t, lead, f = m.min_gap
        min_gap = {"value": _r(g), "time": _r(t), "leader": lead, "follower": f}
    return {
        "format": FORMAT,
        "scenario": scn.name,
        "controller": controller,
        "sumo": libsumo.getVersion()[1].removeprefix("SUMO ").strip(),
        "path": list(path),
        "verdict": verdict,
        "merged": merged,
        "merge_time": _r(m.merge[0]) if m.merge else None,
        "merge_x": _r(m.merge[1]) if m.merge else None,
        "min_gap": min_gap,
        "collisions": m.collisions,
        "gap_violations": m.violations,
        "emergency_braking": [
            {"time": _r(tb), "vehicle": vid, "decel": _r(d)}
            for vid, (tb, d) in sorted(m.braking.items(), key=lambda kv: (kv[1][0], kv[0]))
        ],
        "plan_divergence_m": _r(m.divergence),
    }


def _decide(scn: Scenario, vehicles: list[Vehicle], controller: str, P: Params) -> Plan:
    from strategies.arith import Undefined
    from strategies.controllers import plan as controller_plan

    try:
        return controller_plan(merge_state(scn.target, vehicles, P), controller, P, FLOAT)
    except Undefined as exc:
        # A formula undefined in this state (e.g. R at rest) is no decision: R is held
        # and asked again later, the run ends in a non-safe verdict, it does not crash.
        return Plan(controller, (), False, note=f"controller undefined: {exc}")


def _check_insertion(scn: Scenario, geo: Geometry, res: dict[str, dict[int, Any]]) -> None:
    """Every vehicle must be on the road at t = 0 at exactly its scenario state."""
    for veh in scn.vehicles:
        r = res.get(veh.id)
        if r is None:
            raise RuntimeError(f"{scn.source}: SUMO did not insert vehicle {veh.id!r} at t = 0")
        lane, x = geo.from_sumo(r[_LANE], r[_POS])
        if lane != veh.lane or abs(x - veh.x) > 1e-6 or abs(r[_SPEED] - veh.v) > 1e-6:
            raise RuntimeError(
                f"{scn.source}: SUMO inserted {veh.id!r} at ({lane}, x={x}, v={r[_SPEED]}),"
                f" not at ({veh.lane}, x={veh.x}, v={veh.v})"
            )


def replay_scenario(scn: Scenario, controller: str, replayer: Replayer | None = None) -> dict[str, Any]:
    """Replay one scenario (in ``replayer`` if given, else in a Replayer of its own)."""
    if replayer is not None:
        return replayer.run(scn, controller)
    with Replayer() as rp:
        return rp.run(scn, controller)


def replay_files(
    paths: list[str], controller: str, progress: ProgressFn | None = None
) -> list[dict[str, Any]]:
    """Replay every scenario file under ``paths``.  All files are loaded and validated
    first, so an ``InputError`` comes before anything is simulated.  Each result also
    carries ``source`` (the file) and ``expect`` (its expected verdict or None)."""
    from scenarios.files import collect
    from scenarios.scenario import load

    if controller not in CONTROLLERS:
        raise ValueError(f"unknown controller {controller!r} (one of {', '.join(CONTROLLERS)})")
    files = collect(paths)
    scenarios = [load(p) for p in files]
    out: list[dict[str, Any]] = []
    with Replayer() as rp:
        for i, (path, scn) in enumerate(zip(files, scenarios, strict=True)):
            res = rp.run(scn, controller)
            res["source"] = path
            res["expect"] = scn.expect.get(controller)
            out.append(res)
            if progress is not None:
                progress(i + 1, len(files), path, res)
    return out


__all__ = [
    "CONTROLLERS",
    "FORMAT",
    "Replayer",
    "merge_state",
    "replay_files",
    "replay_scenario",
    "routes_xml",
]
