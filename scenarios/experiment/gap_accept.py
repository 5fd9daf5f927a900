"""Gap acceptance: THE ONE UNPROVED MERGE RULE LEFT in the experiment.

A ramp vehicle in fallback (no adoptable plan) merges by this rule, not by a decision of
``reference``: no proof covers its gap condition (SPEC §3 ``merge.proved`` is not met by
these merges, and the report counts them apart: ``merged_gap``).  It makes most merges in
dense traffic; a later issue replaces it by a proved controller case.

The rule: a waiting R on the acceleration lane merges as soon as the outer-lane gap beside
it is already safe for the ACTUAL SUMO states: to the leader l,
gap ≥ S_safe + v_R τ + v_R²/(2 b_R) − v_l²/(2 b_l); from the follower f,
gap ≥ S_safe + v_f τ + v_f²/(2 b_f) − v_R²/(2 b_R) (b the Table 1 decelerations,
τ = ``GAP_REACTION``).  Neither neighbour may be in a running plan (it would not react to
R), and every vehicle behind under a plan or the shield must be in Inv behind R (the
shield's entry condition for a cut-in: ``Shield.entry_ok``).

While it waits on the acceleration lane R is commanded (default speed mode, so SUMO's
safe speed behind a leader still applies) towards the longest nearby gap (``seek``), never
faster than lets it stop at ``WAIT_DECEL`` × decel ``WAIT_STOP`` m before the lane end.
"""

from __future__ import annotations

import math
from bisect import bisect_right
from typing import TYPE_CHECKING, Any

from scenarios.experiment.observe import LaneRows
from scenarios.replay import LC_MODE_DEFAULT, LC_MODE_PLAN
from scenarios.replay_sumo import SPEED, Results

if TYPE_CHECKING:
    from scenarios.experiment.driver import Preemptive

GAP_REACTION = 0.5  # s: reaction time assumed by gap acceptance (both neighbours)
WAIT_DECEL = 0.5  # × Table 1 decel: a waiting R can always stop at this rate before the lane end
WAIT_STOP = 5.0  # m before L_b where a waiting R would come to rest
SEEK_RANGE, SEEK_GAIN = 60.0, 0.4  # a waiting R lines up with the longest gap within 60 m
LC_CLEAR = 80.0  # m: LC2013 may merge a waiting R only with no planned vehicle this close
# Letting LC2013 merge a waiting R as well (beside gap acceptance) was measured worse at
# 1400/500 and 1800/600 (600 s, seed 0: mainline delay 8.8 → 59 s and 18.5 → 77 s): off.
WAIT_LC2013 = False


def seek(ctl: Preemptive, res: Results, outer: list[tuple[float, str]], i: int, x_R: float, tR: str) -> float:
    """Speed that brings a waiting R beside the longest outer-lane gap within
    ``SEEK_RANGE`` m: the gap's speed plus ``SEEK_GAIN`` × the distance to its middle."""
    best: tuple[float, float, float] | None = None  # (length, middle for R's front, speed)
    n = len(outer)
    for j in range(max(0, i - 3), min(n, i + 3) + 1):
        lead = outer[j] if j < n else None
        fol = outer[j - 1] if j > 0 else None
        front = lead[0] - ctl.length[ctl.vtypes[lead[1]]] if lead else x_R + 2 * SEEK_RANGE
        back = fol[0] if fol else x_R - 2 * SEEK_RANGE
        middle = (front + back + ctl.length[tR]) / 2
        if abs(middle - x_R) > SEEK_RANGE:
            continue
        v = res[fol[1]][SPEED] if fol else (res[lead[1]][SPEED] if lead else ctl.v_max)
        if best is None or front - back > best[0]:
            best = (front - back, middle, v)
    if best is None:
        return ctl.v_max
    return min(ctl.v_max, best[2] + SEEK_GAIN * (best[1] - x_R))


def gap_accept(ctl: Preemptive, veh_api: Any, res: Results, rows: LaneRows) -> None:
    """One step of the rule for every waiting R (module docstring); counted as
    ``gap_accepts``; the lane change itself is requested before the next step."""
    if not ctl.waiting:
        return
    S, tau, L_b = ctl.S, GAP_REACTION, float(ctl.P.L_b)
    outer = rows[1]
    xs = [x for x, _ in outer]
    under = ctl.owner.keys() | ctl.braking
    for x_R, R in rows[0]:
        if R not in ctl.waiting or x_R < 0.0 or ctl.merging.get(R) in ("gap?", "free", "plan"):
            continue
        v_R = res[R][SPEED]
        tR = ctl.vtypes[R]
        i = bisect_right(xs, x_R)
        v_stop = math.sqrt(2 * WAIT_DECEL * ctl.decel[tR] * max(0.0, L_b - WAIT_STOP - x_R))
        # At least v_min while it can still stop: R stays within reach of a plan (Eq 15).
        v_min = float(ctl.P.v_min)
        veh_api.setSpeed(R, max(0.0, min(max(seek(ctl, res, outer, i, x_R, tR), v_min), v_stop)))
        if x_R + v_R * ctl.dt > L_b:
            continue
        ok = True
        if i < len(outer):
            lead = outer[i][1]
            tl = ctl.vtypes[lead]
            v_l = res[lead][SPEED]
            gap = outer[i][0] - ctl.length[tl] - x_R
            brake = v_R * v_R / (2 * ctl.decel[tR]) - v_l * v_l / (2 * ctl.decel[tl])
            ok = gap >= S + v_R * tau + max(0.0, brake) and lead not in under
        if ok and i > 0:
            fol = outer[i - 1][1]
            tf = ctl.vtypes[fol]
            v_f = res[fol][SPEED]
            gap = x_R - ctl.length[tR] - outer[i - 1][0]
            brake = v_f * v_f / (2 * ctl.decel[tf]) - v_R * v_R / (2 * ctl.decel[tR])
            ok = gap >= S + v_f * tau + max(0.0, brake) and fol not in under
        if ok and not ctl.shield.entry_ok(rows, res, 1, R, x_R, v_R, under):
            ctl.stats.gap_refused_entry += 1
            ok = False
        how = ctl.merging.get(R)
        if ok:
            if how == "lc":
                veh_api.setLaneChangeMode(R, LC_MODE_PLAN)
            ctl.merging[R] = "gap?"
            ctl.stats.gap_accepts += 1
            continue
        # No safe gap now: LC2013 (SUMO's own secure-gap merge, with cooperative
        # followers) may merge R, but only while no planned vehicle is beside it.
        near = [outer[j][1] for j in (i - 2, i - 1, i, i + 1) if 0 <= j < len(outer)
                and abs(outer[j][0] - x_R) < LC_CLEAR]
        want = WAIT_LC2013 and not any(v in under for v in near)
        if want and how != "lc":
            veh_api.setLaneChangeMode(R, LC_MODE_DEFAULT)
            ctl.merging[R] = "lc"
        elif not want and how == "lc":
            veh_api.setLaneChangeMode(R, LC_MODE_PLAN)
            del ctl.merging[R]
