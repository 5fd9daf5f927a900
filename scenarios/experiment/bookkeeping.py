"""The ramp's decision order, the merges' bookkeeping, the lanes held in the zone and the
relaxed IDM headway of released vehicles (functions of the driver's state,
``driver.Preemptive``)."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

from mergeproof.scenarios.experiment.decide import CONTROL_X, MAIN_ZONE_HI, REPLAN_PERIOD, gates_ok, round_of
from mergeproof.scenarios.experiment.observe import LaneRows
from mergeproof.scenarios.replay import LC_MODE_DEFAULT
from mergeproof.scenarios.replay_sumo import LANE, SPEED, Results

if TYPE_CHECKING:
    from mergeproof.scenarios.experiment.driver import Preemptive

RELAX_RATE = 0.05  # s of IDM headway (and 0.1 m of minGap) regained per s after a plan ends
RELAX_STEP = 0.1  # s of IDM headway beyond what the gap holds now: IDM opens it gently


def decide_ramp(ctl: Preemptive, veh_api: Any, t: float, k: int, res: Results, rows: LaneRows) -> None:
    """Every ramp vehicle past ``CONTROL_X`` in no plan and not under the shield is
    decided once it is due (on entering, then at every whole ``REPLAN_PERIOD``), all due
    ones in one round
    (``decide.round_of``); until it has a plan it follows ``fallback`` (``waiting``).
    First, at every whole period, the running plans are revalidated (``revalidate``)."""
    if k % round(REPLAN_PERIOD / ctl.dt) == 0:
        revalidate(ctl, veh_api, t, res, rows)
    due = []
    for x_R, R in rows[0]:
        if x_R < CONTROL_X or R in ctl.owner or R in ctl.braking:
            continue
        if x_R < 0.0 and res[R][SPEED] <= 0.0:
            # At rest short of the lane no case plans R (Ref-15): plan() would answer
            # fallback, so R follows it without being asked (not IDM's own driving).
            ctl.waiting.add(R)
            continue
        if t + 1e-9 >= ctl.next_ask.get(R, -math.inf):
            # Asked again on the next whole period, so that the waiting vehicles share
            # rounds (one look at the mainline's domain per round, ``decide.round_of``).
            ctl.next_ask[R] = (math.floor(t / REPLAN_PERIOD + 1e-9) + 1) * REPLAN_PERIOD
            due.append((x_R, R))
    if due:
        round_of(ctl, veh_api, t, k, res, rows, due)


def revalidate(ctl: Preemptive, veh_api: Any, t: float, res: Results, rows: LaneRows) -> None:
    """Every running plan whose ramp vehicle is still on the ramp lane and none of whose
    lane changes is under way is asked again, once a period, whether the shield would
    make its changes as planned (``decide.gates_ok`` on what is observed now, traffic on
    no plan at its speed).  If not, it is ended (``replanned``) while R still has the
    lane ahead of it, and R is decided again in this round: ended at the gate instead, a
    plan left R braking to rest near L_b, where no gap is long enough for a truck
    starting from rest (1000/600, seed 2: 342 s at rest at x = 195 m).  At plain speeds,
    not with the adoption's allowance: ending costs R its plan, and it may find no other
    (1400/600, seed 0: a plan ended at x = 75 m, 44 m before its merge, left R at rest at
    x = 195 m for the rest of the run), so only a plan the gate would refuse if traffic
    kept its speed is ended (1000/600, seed 0: 25 plans ended against 29 with the
    allowance, ramp delay 3.50 against 3.56 s).  Ending a plan is a hand-back, as the
    shield's own; a plan whose gate is past is the shield's."""
    on_ramp = {R for _, R in rows[0]}
    for act in list(ctl.active):
        if act.target not in on_ramp or any(ctl.tracks[v].requested for v in act.ids if v in ctl.tracks):
            continue
        if not gates_ok(ctl, act.plan, res, rows, since=t - act.t_dec, allowance=False):
            ctl.stats.replanned += 1
            ctl.end_plan(veh_api, act, res, t)


def merged(ctl: Preemptive, veh_api: Any, res: Results, rows: LaneRows) -> None:
    """Ramp vehicles that have entered the outer lane leave the ramp bookkeeping; each
    merge is counted by the case path of the plan it was made on (``merged_paths``), and
    a ramp vehicle found off the ramp lane without one is counted (``unplanned_merges``:
    SPEC §3 ``merge.proved`` at run time, 0 by construction)."""
    on_ramp = {vid for _, vid in rows[0]}
    for vid in ctl.ramp_ids - on_ramp - ctl.merging.keys():
        if vid in res:
            ctl.stats.unplanned_merges += 1
        ctl.ramp_ids.discard(vid)
    for vid in list(ctl.merging):
        r = res.get(vid)
        if r is None:
            del ctl.merging[vid]
            continue
        if ctl.lane_map[r[LANE]][0] != 0:
            ctl.stats.merged_plan += 1
            ctl.stats.merged_paths[ctl.merging.pop(vid)] += 1
            ctl.waiting.discard(vid)
            ctl.ramp_ids.discard(vid)


def hold_lanes(ctl: Preemptive, veh_api: Any, rows: LaneRows) -> None:
    """The roadside unit keeps every vehicle in its lane up to ``MAIN_ZONE_HI``, the end
    of its zone; past it SUMO's own lane changing (LC2013) takes over, unless a plan
    still controls the vehicle (``driver.Preemptive.to_sumo`` hands it over then).  A
    held vehicle found in another mainline lane than at the last step on no plan is
    counted (``zone_lane_changes``: 0 by construction, measured as ``unplanned_merges``).

    Why: the proofs' traffic models keep traffic outside a plan in its lane (SPEC §7),
    and LC2013 does not: its keep-right changes filled the very gaps the plans merged
    into.  At 1000/500, seed 0, 300 s measured, with the controller before Ref-19: 24
    plans handed back and a ramp delay of 198.5 s with LC2013 in the zone, 18 and 4.3 s
    with the lanes held (none: 4.3 s)."""
    for li in (1, 2):
        for x, vid in rows[li]:
            if vid not in ctl.held:
                continue
            if x > MAIN_ZONE_HI:
                ctl.held.discard(vid)
                ctl.lane_of.pop(vid, None)
                if vid not in ctl.owner:
                    veh_api.setLaneChangeMode(vid, LC_MODE_DEFAULT)
                continue
            if ctl.lane_of.get(vid, li) != li and vid not in ctl.owner:
                ctl.stats.zone_lane_changes += 1
            ctl.lane_of[vid] = li


def relax(ctl: Preemptive, veh_api: Any, vid: str, res: Results, t: float) -> None:
    """Plans leave S_safe (1.24 m) between vehicles; IDM (minGap 2 m, τ 1 s) would brake
    hard to restore its own gap at once.  ``vid``, handed back to SUMO now, gets τ and
    minGap that fit the gap it has to its leader if it is closer than IDM's desired gap,
    before SUMO's next step (a vehicle released by the shield before a step braked at
    9 m/s² in that step when this waited for the step's end); regained in ``relax_gaps``.
    Closing in too: IDM's Δv term still brakes for the closing speed, and the shield
    released it in Inv; with its full τ IDM braked at 7.7 m/s² at 15 m, closing at 0.9 m/s."""
    li = ctl.where(res, vid)[0]
    row = ctl.rows[li]
    i = next((j for j, (_, u) in enumerate(row) if u == vid), None)
    if i is None or i + 1 >= len(row):
        return
    xf, (xl, lead) = row[i][0], row[i + 1]
    relax_behind(ctl, veh_api, vid, lead, xl - ctl.length[ctl.vtypes[lead]] - xf, res, t)


def relax_behind(ctl: Preemptive, veh_api: Any, vid: str, lead: str, gap: float, res: Results, t: float
                 ) -> None:
    """``relax`` for ``vid`` ``gap`` m (bumper to bumper) behind ``lead``: also the
    unplanned vehicle a planned lane change puts ``lead`` in front of (``driver``): the
    plan keeps its Room_ρ, and IDM braked at 9 m/s² for a merge 7.7 m ahead at 26 m/s
    (1400/500, seed 2)."""
    v = max(res[vid][SPEED], 1.0)
    mg = min(ctl.min_gap, max(0.5, gap - 0.5))
    tau = min(ctl.tau, max(0.1, (gap - mg - closing(ctl, res, vid, lead)) / v))
    if tau < ctl.tau or mg < ctl.min_gap:
        ctl.relax[vid] = (t, tau, mg)
        veh_api.setTau(vid, tau)
        veh_api.setMinGap(vid, mg)
        ctl.stats.relaxed += 1


def relax_gaps(ctl: Preemptive, veh_api: Any, t: float, k: int, res: Results, rows: LaneRows) -> None:
    """The relaxed τ and minGap (``relax``) regained at ``RELAX_RATE``, no faster than the
    gap opens (SUMO's per-vehicle ``setTau`` / ``setMinGap``)."""
    if ctl.relax and k % 10 == 0:
        gaps = leader_gaps(ctl, rows)
        for vid, (t0, tau0, mg0) in list(ctl.relax.items()):
            if vid not in res:
                del ctl.relax[vid]
                continue
            if vid in ctl.owner:
                continue
            tau = min(ctl.tau, tau0 + RELAX_RATE * (t - t0))
            mg = min(ctl.min_gap, mg0 + 2 * RELAX_RATE * (t - t0))
            near = gaps.get(vid)
            if near is not None:
                # Regained no faster than the gap opens: a τ the gap is far from makes IDM
                # brake beyond Table 1 decel (9 m/s² at 3.9 m and 26 m/s, seen at 1000/300).
                gap, lead = near
                v = max(res[vid][SPEED], 1.0)
                mg = min(mg, max(mg0, gap - 0.5))
                tau = min(tau, max(tau0, (gap - mg - closing(ctl, res, vid, lead)) / v) + RELAX_STEP)
            veh_api.setTau(vid, tau)
            veh_api.setMinGap(vid, mg)
            if tau >= ctl.tau and mg >= ctl.min_gap:
                del ctl.relax[vid]


def leader_gaps(ctl: Preemptive, rows: LaneRows) -> dict[str, tuple[float, str]]:
    """(bumper gap, leader) in its lane of every relaxed vehicle (the mainline lanes)."""
    out: dict[str, tuple[float, str]] = {}
    for li in (1, 2):
        row = rows[li]
        for (xf, f), (xl, lead) in zip(row, row[1:], strict=False):
            if f in ctl.relax:
                out[f] = (xl - ctl.length[ctl.vtypes[lead]] - xf, lead)
    return out


def closing(ctl: Preemptive, res: Results, vid: str, lead: str) -> float:
    """IDM's dynamic term of its desired gap, v Δv / 2√(a b), for ``vid`` closing in on
    ``lead`` (0 when not closing): a τ fitted to the gap alone left IDM braking at 5 m/s²
    on a released vehicle 10.8 m behind its leader, closing at 1.6 m/s."""
    v = res[vid][SPEED]
    dv = v - res[lead][SPEED] if lead in res else 0.0
    vt = ctl.vtypes[vid]
    return max(0.0, v * dv / (2 * math.sqrt(ctl.accel[vt] * ctl.decel[vt])))
