"""reference's runtime shield in real libsumo replays (scenarios/replay_shield.py): the
monitor and its braking response, silence on a free road, a refused entry, hand-backs
that wait for Inv.  Each expectation is recomputed from the observed trace with the
shield's own formulas (strategies/shield.py), not copied from a run."""

from __future__ import annotations

from typing import Any

import pytest
from mergeproof.scenarios.network import geometry
from mergeproof.scenarios.replay import Replayer
from mergeproof.scenarios.replay_shield import REASONS
from mergeproof.scenarios.replay_sumo import LANE, POS, SPEED, SPEED_MODE_DEFAULT, SPEED_MODE_PLAN
from mergeproof.scenarios.scenario import Scenario, validate
from mergeproof.strategies.arith import FLOAT
from mergeproof.strategies.kinematics import Trajectory
from mergeproof.strategies.params import DEFAULT as P
from mergeproof.strategies.plan import Plan, VehiclePlan
from mergeproof.strategies.shield import inv, safe_step

pytestmark = pytest.mark.sumo

S = float(P.S_safe)
DT = float(P.step)
FAR_R = {"id": "R", "type": "CAV", "lane": "ramp", "x": -380.0, "v": 0.0}


def scenario(vehicles: list[dict[str, Any]], horizon: float = 15.0) -> Scenario:
    return validate({"format": "mergeproof.scenario/1", "name": "shield", "horizon": horizon, "target": "R",
                     "vehicles": vehicles}, "<shield>")


def veh(id: str, lane: str, x: float, v: float, type: str = "CAV", **kw: Any) -> dict[str, Any]:
    return {"id": id, "type": type, "lane": lane, "x": x, "v": v, **kw}


def hold_speed(id: str, vtype: str, lane: str, x: float, v: float, **kw: Any) -> VehiclePlan:
    """A planned vehicle that keeps its speed (and, with ``lane_change``, changes lanes)."""
    return VehiclePlan(id, vtype, lane, Trajectory(x, v, ((0.0, 0.0),)), **kw)


def plan_of(*vps: VehiclePlan, merge_time: float | None = None) -> Plan:
    return Plan("test", ("test",), True, vps, merge_time=merge_time)


class Trace:
    """Per step (key: step index): each vehicle's logical lane, front x, speed, speed mode."""

    def __init__(self, scn: Scenario) -> None:
        self.geo = geometry(scn.world())
        self.steps: list[dict[str, tuple[str, float, float, int]]] = []

    def __call__(self, t: float, res: dict[str, dict[int, Any]]) -> None:
        import libsumo

        row = {}
        for vid, r in res.items():
            lane, x = self.geo.from_sumo(r[LANE], r[POS])
            row[vid] = (lane, x, r[SPEED], libsumo.vehicle.getSpeedMode(vid))
        self.steps.append(row)

    def pair(self, k: int, f: str, lead: str) -> tuple[float, float, float]:
        """(gap, v_f, v_l) at step k, f behind ``lead``."""
        lf, ll = self.steps[k][f], self.steps[k][lead]
        assert lf[0] == ll[0] and ll[1] > lf[1]
        return ll[1] - float(P.types[lead_type(lead)].length) - lf[1], lf[2], ll[2]


TYPES: dict[str, str] = {}


def lead_type(vid: str) -> str:
    return TYPES[vid]


@pytest.fixture(scope="module")
def rp():
    with Replayer() as r:
        yield r


def run(rp: Replayer, scn: Scenario, plan: Plan | None = None, guard: bool = True) -> tuple[dict, Trace]:
    TYPES.clear()
    TYPES.update({v.id: v.type for v in scn.vehicles})
    tr = Trace(scn)
    return rp.run(scn, "reference", plan_override=plan, observe=tr, guard=guard), tr


def test_a_hard_braking_leader_makes_the_shield_brake_a_planned_cat(rp: Replayer) -> None:
    """A planned CAT keeps 25 m/s 40 m behind a CAV in no plan that brakes at −4.5 m/s² for
    5 s from t = 2 s (SPEC §4 actions).  Followed blind it runs into it; under the shield
    the monitor fires at the first boundary where Safe_ρ(0) fails, the CAT brakes at
    4 m/s² for that step and leaves the plan in Inv; nothing collides, no gap < S_safe."""
    brake = [{"t": 2.0, "accel": -4.5, "for": 5.0}]
    scn = scenario([FAR_R, veh("l", "outer", -500.0, 25.0, actions=brake),
                    veh("c", "outer", -545.0, 25.0, "CAT")])
    plan = plan_of(hold_speed("c", "CAT", "outer", -545.0, 25.0))
    blind, _ = run(rp, scn, plan, guard=False)
    assert blind["shield"] == [] and blind["verdict"] == "collision"
    res, tr = run(rp, scn, plan)
    assert res["collisions"] == [] and res["gap_violations"] == [] and res["min_gap"]["value"] >= S
    (first, *rest) = res["shield"]
    assert first["vehicle"] == "c" and first["reason"] == "monitor" and rest == []
    k = round(first["t"] / DT)
    # The shield fired at the first boundary where the plan's command (0) fails Safe_ρ,
    # after l started braking; in Inv until then, at the response step and after it.
    safe = [safe_step(FLOAT, P, "CAT", "CAV", *tr.pair(j, "c", "l"), 0.0) for j in range(k + 1)]
    assert k > round(2.0 / DT) and safe == [True] * k + [False]
    assert all(inv(FLOAT, P, "CAT", "CAV", *tr.pair(j, "c", "l")) for j in range(k + 2))
    # The response: −b_f = −4 m/s² over the step (speed mode 32), then SUMO's own driving.
    assert tr.steps[k + 1]["c"][2] - tr.steps[k]["c"][2] == pytest.approx(-0.4, abs=1e-9)
    # Let go at the next boundary (k + 1, in Inv): SUMO drives it from the move after it.
    assert tr.steps[k + 1]["c"][3] == SPEED_MODE_PLAN and tr.steps[k + 2]["c"][3] == SPEED_MODE_DEFAULT
    assert {e["reason"] for e in res["shield"]} <= set(REASONS)


def test_silent_on_a_free_road(rp: Replayer) -> None:
    """A lone planned R merging from the acceleration lane, nobody in any lane: the shield
    never intervenes and the plan is executed as planned (merge at 1.3 s)."""
    scn = scenario([veh("R", "ramp", 20.0, 20.0, "CAT")], horizon=10.0)
    plan = plan_of(hold_speed("R", "CAT", "ramp", 20.0, 20.0, lane_change=1.25, to_lane="outer"),
                   merge_time=1.25)
    res, _ = run(rp, scn, plan)
    assert res["shield"] == [] and res["verdict"] == "safe" and res["path"] == ["test"]
    assert res["merge_time"] == pytest.approx(1.3) and res["plan_divergence_m"] <= 0.005


@pytest.mark.parametrize("other", [
    # ahead on the outer lane, 2 m gap at R's speed: ≥ S_safe and in Inv, but R's
    # reaction step (v ρ = 2 m) is not left: Safe_ρ fails for the mover.
    veh("o", "outer", 27.0, 20.0, actions=[{"t": 0.0, "accel": 0.0, "for": 3.0}]),
    # right behind on the outer lane, 3 m at equal speed: the unplanned follower may
    # accelerate at its A for a step before it reacts, Safe_ρ(A) fails.
    veh("o", "outer", 12.0, 20.0, actions=[{"t": 0.0, "accel": 0.0, "for": 3.0}]),
], ids=["leader-too-close", "unplanned-follower"])
def test_entry_refused(rp: Replayer, other: dict[str, Any]) -> None:
    """R's merge, due in the step from 1.2 s to 1.3 s, is not made: recorded once as
    ``entry`` at the boundary 1.2 s; R stays on the acceleration lane, nothing touches.
    The other vehicle is scripted to hold 20 m/s (IDM would pull away on a free road)."""
    scn = scenario([veh("R", "ramp", 20.0, 20.0), other], horizon=3.0)
    plan = plan_of(hold_speed("R", "CAV", "ramp", 20.0, 20.0, lane_change=1.25, to_lane="outer"),
                   merge_time=1.25)
    res, tr = run(rp, scn, plan)
    assert res["shield"][0] == {"t": 1.2, "vehicle": "R", "reason": "entry"}
    assert tr.steps[13]["R"][0] == "ramp" and res["path"][:2] == ["test", "fallback"]
    assert res["collisions"] == [] and res["verdict"] != "diverged"
    blind, _ = run(rp, scn, plan, guard=False)
    assert blind["merge_time"] == pytest.approx(1.3)  # the change the shield refused is real


def test_handback_outside_inv_waits_for_inv(rp: Replayer) -> None:
    """A planned CAT adopted 3 m behind a CAV at 20 m/s (≥ S_safe, outside Inv, which asks
    for S_safe + 400/8 − 400/9 ≈ 6.8 m): the shield answers ``outside_invariant``, hands the
    plan back and holds the CAT, braking at 4 m/s², exactly until Inv holds against its
    leader at a step boundary; only then does SUMO drive it.  One record for the episode."""
    scn = scenario([FAR_R, veh("l", "outer", -500.0, 20.0), veh("c", "outer", -508.0, 20.0, "CAT")])
    res, tr = run(rp, scn, plan_of(hold_speed("c", "CAT", "outer", -508.0, 20.0)))
    assert res["shield"] == [{"t": 0.0, "vehicle": "c", "reason": "outside_invariant"}]
    ok = [inv(FLOAT, P, "CAT", "CAV", *tr.pair(j, "c", "l")) for j in range(len(tr.steps))]
    n = ok.index(True)
    assert n >= 2  # a real wait: more than the response step
    for j in range(n):
        assert tr.steps[j + 1]["c"][2] - tr.steps[j]["c"][2] == pytest.approx(-0.4, abs=1e-9), j
    assert tr.steps[n]["c"][3] == SPEED_MODE_PLAN and tr.steps[n + 1]["c"][3] == SPEED_MODE_DEFAULT
    assert res["collisions"] == [] and res["gap_violations"] == []


def test_plan_end_waits_for_inv_after_a_cut_in(rp: Replayer) -> None:
    """The plan's end (t_merge + plan_hold = 11 s) is a hand-back too.  A CAV in no plan
    changes (scripted, SPEC §4, held at 20 m/s till then) from the inner lane 4 m in front of
    the planned CAT in the step that ends at 10.9 s, the last one the plan commands: read at
    10.9 s, where the plan hands the CAT back, it is outside Inv, so it is not let go but
    held (``hold``), braking, until Inv holds."""
    script = [{"t": 0.0, "accel": 0.0, "for": 10.9}, {"t": 10.9, "lane": "outer"}]
    u = veh("u", "inner", -981.0, 20.0, actions=script)
    scn = scenario([FAR_R, veh("c", "outer", -990.0, 20.0, "CAT"), u], horizon=14.0)
    res, tr = run(rp, scn, plan_of(hold_speed("c", "CAT", "outer", -990.0, 20.0), merge_time=1.0))
    k = 109
    assert tr.steps[k]["u"][0] == "outer" and tr.steps[k - 1]["u"][0] == "inner"
    assert res["shield"] == [{"t": 10.9, "vehicle": "c", "reason": "hold"}]
    ok = [inv(FLOAT, P, "CAT", "CAV", *tr.pair(j, "c", "u")) for j in range(k, len(tr.steps))]
    n = ok.index(True)
    assert n >= 1
    for j in range(k, k + n):
        assert tr.steps[j + 1]["c"][2] - tr.steps[j]["c"][2] == pytest.approx(-0.4, abs=1e-9), j
    assert tr.steps[k + n + 1]["c"][3] == SPEED_MODE_DEFAULT
