"""The proved shield on the experiment's states (``scenarios.experiment.shielding`` and the
driver's use of it): units on scripted states, no simulation."""

from __future__ import annotations

import random
from typing import Any

import pytest
from mergeproof.scenarios.experiment import Preemptive
from mergeproof.scenarios.experiment.decide import gates_ok
from mergeproof.scenarios.experiment.observe import lanes
from mergeproof.scenarios.experiment.shielding import Move, Shield
from mergeproof.scenarios.network import geometry
from mergeproof.scenarios.replay_sumo import LANE, POS, SPEED
from mergeproof.strategies.arith import FLOAT
from mergeproof.strategies.kinematics import Trajectory
from mergeproof.strategies.params import DEFAULT
from mergeproof.strategies.plan import LANES, Plan, VehiclePlan
from mergeproof.strategies.shield import command_lane, inv, reach_gap, safe_step

TYPES = ("CAV", "CAT")


def test_reach_gap_is_beyond_every_intervention() -> None:
    rng = random.Random(7)
    v_max = float(DEFAULT.v_max)
    for _ in range(3000):
        ft, lt = rng.choice(TYPES), rng.choice(TYPES)
        v_f, v_l = rng.uniform(0, v_max), rng.choice((0.0, rng.uniform(0, v_max)))
        a = rng.uniform(-float(DEFAULT.types[ft].decel), float(DEFAULT.types[ft].accel))
        g = float(reach_gap(FLOAT, DEFAULT, ft, v_f)) + 1e-6
        assert inv(FLOAT, DEFAULT, ft, lt, g, v_f, v_l)
        assert safe_step(FLOAT, DEFAULT, ft, lt, g, v_f, v_l, a)
    # Not vacuous: a little closer, the worst leader (at rest) makes a CAT at full
    # acceleration fail the monitor.
    g = float(reach_gap(FLOAT, DEFAULT, "CAT", 25.0)) - 0.01
    assert not safe_step(FLOAT, DEFAULT, "CAT", "CAV", g, 25.0, 0.0, float(DEFAULT.types["CAT"].accel))


def _rows(rng: random.Random, vtypes: dict[str, str]) -> tuple[list[list[tuple[float, str]]], dict[str, Any]]:
    res: dict[str, Any] = {}
    rows: list[list[tuple[float, str]]] = [[], [], []]
    x = -500.0
    for i in range(40):
        vid = f"v{i}"
        vtypes[vid] = rng.choice(TYPES)
        x += rng.uniform(6.0, 60.0)
        res[vid] = {SPEED: rng.uniform(0.0, float(DEFAULT.v_max))}
        rows[1].append((x, vid))
    return rows, res


def test_the_far_filter_answers_as_command_lane_over_everyone_ahead() -> None:
    rng = random.Random(3)
    for _ in range(40):
        vtypes: dict[str, str] = {}
        rows, res = _rows(rng, vtypes)
        sh = Shield(DEFAULT, vtypes)
        for x_f, f in rows[1]:
            full = [(vtypes[lid], x_l - float(DEFAULT.types[vtypes[lid]].length) - x_f, res[lid][SPEED])
                    for x_l, lid in rows[1] if x_l > x_f]
            near = sh.ahead(rows, res, 1, x_f, f)
            assert len(near) <= len(full)
            a = rng.uniform(-4.0, 1.5)
            assert sh.command(f, res[f][SPEED], near, a) == \
                command_lane(FLOAT, DEFAULT, vtypes[f], res[f][SPEED], full, a)


def test_change_block_names_each_entry_condition() -> None:
    vtypes = {"m": "CAV", "l": "CAV", "p": "CAV", "u": "CAT"}
    sh = Shield(DEFAULT, vtypes)

    def block(x_l: float, x_p: float | None, v_p: float, x_u: float | None) -> str | None:
        res = {"m": {SPEED: 20.0}, "l": {SPEED: 20.0}, "p": {SPEED: v_p}, "u": {SPEED: 25.0}}
        row = sorted([(x_l, "l")] + ([(x_p, "p")] if x_p is not None else [])
                     + ([(x_u, "u")] if x_u is not None else []))
        return sh.change_block([[], row, []], res, Move("m", "CAV", 100.0, 20.0, 1), 0.0, {"p"})

    assert block(150.0, None, 20.0, None) is None  # 45 m to the leader's rear, nobody behind
    # 3 m to the new leader at equal speed: in Inv, but not with a step of reaction (2 m).
    assert block(108.0, None, 20.0, None) == "lane_change.ahead"
    # A planned follower 10 m behind, 8 m/s faster: not in Inv behind the mover.
    assert block(150.0, 85.0, 28.0, None) == "lane_change.planned_follower"
    assert block(150.0, 85.0, 20.0, None) is None  # the same at equal speed: in Inv
    # The unplanned CAT 15 m behind at 25 m/s: its own Safe_ρ (any command up to A_f) fails.
    assert block(150.0, None, 20.0, 80.0) == "lane_change.follower"
    assert block(150.0, None, 20.0, 20.0) is None  # 75 m back: fine


class _Api:
    """Records the TraCI calls of ``Preemptive``."""

    def __init__(self) -> None:
        self.calls: list[tuple[Any, ...]] = []

    def __getattr__(self, name: str) -> Any:
        return lambda *a: self.calls.append((name, *a))

    def speeds(self, vid: str) -> list[float]:
        return [c[2] for c in self.calls if c[0] == "setSpeed" and c[1] == vid]


def _driver(vtypes: dict[str, str]) -> Preemptive:
    geo = geometry(DEFAULT)
    lane_map = {lid: (LANES.index(lane), off) for lid, (lane, off) in geo.lane_offsets().items()}
    return Preemptive(DEFAULT, geo, vtypes, lane_map)


@pytest.mark.parametrize(("gap", "reason"), [(3.0, "monitor"), (1.0, "outside_invariant")])
def test_a_braking_answer_brakes_and_hands_the_plan_back(gap: float, reason: str) -> None:
    # f follows a constant-speed plan at 25 m/s behind l, unplanned, at the same speed.
    ctl = _driver({"f": "CAV", "l": "CAV", "g": "CAV"})
    api = _Api()
    x_f = 50.0
    res = {"f": {LANE: "merge_1", POS: x_f, SPEED: 25.0},
           "g": {LANE: "merge_1", POS: x_f - 40.0, SPEED: 25.0},
           "l": {LANE: "merge_1", POS: x_f + 5.0 + gap, SPEED: 25.0}}
    plan = Plan("reference", ("test",), True, (
        VehiclePlan("f", "CAV", "outer", Trajectory(x_f, 25.0, ((0.0, 0.0),))),
        VehiclePlan("g", "CAV", "outer", Trajectory(x_f - 40.0, 25.0, ((0.0, 0.0),)))))
    ctl.adopt(api, plan, "f", 0.0, 0, 1.0)
    ctl.rows = lanes(res, ctl.lane_map)
    ctl.before_step(api, 1, res)
    assert ctl.stats.shield[reason] == 1 and ctl.stats.handed_back == 1
    assert not ctl.owner and not ctl.active  # the whole plan is handed back
    assert api.speeds("f") == [pytest.approx(25.0 - 4.5 * 0.1)]  # brakes at b_f for the step
    assert "f" in ctl.braking
    assert api.speeds("g") == [-1] and "g" not in ctl.braking  # g is in Inv: back to SUMO at once
    # Next step (the same observations): in Inv (``monitor``) f is released to SUMO;
    # outside it, it keeps braking until a step finds it in Inv.
    ctl.before_step(api, 2, res)
    if reason == "monitor":
        assert api.speeds("f")[-1] == -1 and "f" not in ctl.braking
        assert ctl.stats.shield_brake_steps == 1
        return
    assert api.speeds("f")[-1] == pytest.approx(25.0 - 4.5 * 0.1) and "f" in ctl.braking
    res["l"][POS] = x_f + 5.0 + 30.0
    ctl.rows = lanes(res, ctl.lane_map)
    ctl.before_step(api, 3, res)
    assert api.speeds("f")[-1] == -1 and "f" not in ctl.braking
    assert ctl.stats.shield_brake_steps == 2


def test_a_plan_that_traffic_leaves_alone_is_not_touched() -> None:
    ctl = _driver({"f": "CAV", "l": "CAV"})
    api = _Api()
    res = {"f": {LANE: "merge_1", POS: 50.0, SPEED: 25.0}, "l": {LANE: "merge_1", POS: 90.0, SPEED: 25.0}}
    f = VehiclePlan("f", "CAV", "outer", Trajectory(50.0, 25.0, ((0.0, 0.0),)))
    plan = Plan("reference", ("test",), True, (f,))
    ctl.adopt(api, plan, "f", 0.0, 0, 1.0)
    ctl.rows = lanes(res, ctl.lane_map)
    ctl.before_step(api, 1, res)
    assert sum(ctl.stats.shield.values()) == 0 and ctl.owner
    assert api.speeds("f") == [pytest.approx(25.0)]


@pytest.mark.parametrize(("lead_gap", "ok"), [(1.5, False), (30.0, True)])
def test_a_plan_whose_merge_the_shield_would_refuse_is_not_adopted(lead_gap: float, ok: bool) -> None:
    # R merges at t = 1 s behind a planned leader at its speed: 1.5 m (S_safe, not a
    # step of reaction) is refused at the gate; 30 m is not.
    ctl = _driver({"R": "CAV", "a": "CAV"})
    x_R, v = 100.0, 20.0
    x_a = x_R + 5.0 + lead_gap
    res = {"R": {LANE: "merge_0", POS: x_R, SPEED: v}, "a": {LANE: "merge_1", POS: x_a, SPEED: v}}
    plan = Plan("reference", ("test",), True, (
        VehiclePlan("R", "CAV", "ramp", Trajectory(x_R, v, ((0.0, 0.0),)), 1.0, "outer"),
        VehiclePlan("a", "CAV", "outer", Trajectory(x_a, v, ((0.0, 0.0),)))))
    assert gates_ok(ctl, plan, res, lanes(res, ctl.lane_map)) is ok


