"""Scripted vehicles (SPEC §4 ``actions``) replayed in SUMO: windows are followed exactly,
lane changes happen at their t, scripts are never planned over."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest
from mergeproof.scenarios.network import geometry
from mergeproof.scenarios.replay import Replayer
from mergeproof.scenarios.replay_sumo import LANE, POS, SPEED, SPEED_MODE_DEFAULT
from mergeproof.scenarios.scenario import Scenario, validate

pytestmark = pytest.mark.sumo

CORPUS = Path(__file__).resolve().parents[1] / "scenarios" / "corpus"
FAR_R = {"id": "R", "type": "CAV", "lane": "ramp", "x": -380.0, "v": 0.0}
V_MAX = 100 / 3.6


def scenario(vehicles: list[dict[str, Any]], horizon: float = 12.0) -> Scenario:
    return validate({"format": "mergeproof.scenario/1", "name": "script", "horizon": horizon,
                     "vehicles": vehicles}, "<script>")


def veh(id: str, lane: str, x: float, v: float, actions: list[dict[str, Any]] | None = None,
        type: str = "CAV") -> dict[str, Any]:
    out: dict[str, Any] = {"id": id, "type": type, "lane": lane, "x": x, "v": v}
    if actions is not None:
        out["actions"] = actions
    return out


class Trace:
    """Every step's speed and logical lane of each vehicle (``Replayer.run(observe=...)``)."""

    def __init__(self, scn: Scenario) -> None:
        self.geo = geometry(scn.world())
        self.v: dict[str, dict[float, float]] = {}
        self.lane: dict[str, dict[float, str]] = {}

    def __call__(self, t: float, res: dict[str, dict[int, Any]]) -> None:
        key = round(t, 6)
        for vid, r in res.items():
            self.v.setdefault(vid, {})[key] = r[SPEED]
            self.lane.setdefault(vid, {})[key] = self.geo.from_sumo(r[LANE], r[POS])[0]


@pytest.fixture(scope="module")
def rp():
    with Replayer() as r:
        yield r


def run(rp: Replayer, scn: Scenario, controller: str = "none") -> tuple[dict[str, Any], Trace]:
    trace = Trace(scn)
    return rp.run(scn, controller, observe=trace), trace


def test_scripted_leader_brakes_exactly_then_drives_on_its_own(rp: Replayer) -> None:
    import libsumo

    brake = [{"t": 3.0, "accel": -4.5, "for": 2.0}]
    scn = scenario([FAR_R, veh("l", "outer", -600.0, 20.0, brake), veh("f", "outer", -625.0, 20.0)])
    res, tr = run(rp, scn)
    v = tr.v["l"]
    assert v[5.0] - v[3.0] == pytest.approx(-9.0, abs=1e-6)
    for k in range(31, 51):  # every step inside the window: exactly accel * dt
        assert v[k / 10] - v[(k - 1) / 10] == pytest.approx(-0.45, abs=1e-9), k
    # Before and after the window it is IDM's: accelerating on a free road towards v_max.
    assert v[3.0] > v[2.9] and v[5.1] > v[5.0] and v[6.0] > v[5.5]
    assert libsumo.vehicle.getSpeedMode("l") == SPEED_MODE_DEFAULT  # handed back for good
    # Its follower is ordinary traffic; nobody touches it (and nothing collides).
    assert tr.lane["f"][3.0] == "outer"
    assert res["collisions"] == []


def test_window_between_steps_changes_speed_by_accel_times_for(rp: Replayer) -> None:
    scn = scenario([FAR_R, veh("l", "outer", -600.0, 20.0, [{"t": 3.05, "accel": -2.0, "for": 1.5}])])
    _, tr = run(rp, scn)
    v = tr.v["l"]
    assert v[3.1] - v[3.0] == pytest.approx(-0.1, abs=1e-9)  # half a step inside the window
    assert v[4.6] - v[3.0] == pytest.approx(-3.0, abs=1e-6)
    assert v[4.7] > v[4.6]  # its own driving again


def test_speed_stays_in_0_vmax(rp: Replayer) -> None:
    scn = scenario([FAR_R, veh("slow", "outer", -600.0, 3.0, [{"t": 0.0, "accel": -4.5, "for": 2.0}]),
                    veh("fast", "inner", -600.0, 26.0, [{"t": 0.0, "accel": 2.5, "for": 3.0}])], horizon=4.0)
    _, tr = run(rp, scn)
    slow, fast = tr.v["slow"], tr.v["fast"]
    assert min(slow.values()) == 0.0 and slow[1.0] == 0.0 and slow[2.0] == 0.0
    assert slow[0.5] == pytest.approx(3.0 - 2.25, abs=1e-9)
    assert max(fast.values()) == pytest.approx(V_MAX, abs=1e-9)
    assert fast[3.0] == pytest.approx(V_MAX, abs=1e-9)


@pytest.mark.parametrize(("t", "first"), [(6.05, 6.1), (4.0, 4.0)])
def test_scripted_lane_change_happens_at_its_t(rp: Replayer, t: float, first: float) -> None:
    scn = scenario([FAR_R, veh("c", "outer", -600.0, 20.0, [{"t": t, "lane": "inner"}])])
    _, tr = run(rp, scn)
    lanes = tr.lane["c"]
    changed = [s for s, lane in sorted(lanes.items()) if lane == "inner"]
    assert changed[0] == first  # the first step time >= t, as for a planned lane change
    assert all(lane == "outer" for s, lane in lanes.items() if s < first)
    assert lanes[first + 1.0] == "inner"  # and it stays there for now, on its own


def test_scripted_lane_change_while_crossing_edges(rp: Replayer) -> None:
    # The first move carries c from main_in onto merge (x = 0): SUMO drops the request there.
    scn = scenario([FAR_R, veh("c", "outer", -1.0, 20.0, [{"t": 0.0, "lane": "inner"}])], horizon=2.0)
    _, tr = run(rp, scn)
    assert tr.lane["c"][0.0] == "outer" and tr.lane["c"][0.1] == "inner"


def _corpus_with_script(name: str, who: str, actions: list[dict[str, Any]]) -> Scenario:
    doc = json.loads((CORPUS / f"{name}.json").read_text())
    for v in doc["vehicles"]:
        if v["id"] == who:
            v["actions"] = actions
    return validate(doc, f"<{name}+script>")


@pytest.mark.parametrize("controller", ["paper", "reference"])
def test_the_script_wins_over_a_plan(rp: Replayer, controller: str, monkeypatch: pytest.MonkeyPatch) -> None:
    """Both controllers' first plan here has q+1 decelerate (lc.rear_yields); q+1 is
    scripted, so it follows its script, not the plan, and the controller was told."""
    import mergeproof.scenarios.replay_run as replay_run

    real, seen = replay_run.decide, []

    def spy(state: Any, ctl: str, P: Any) -> Any:
        seen.append(state.fixed)
        return real(state, ctl, P)

    monkeypatch.setattr(replay_run, "decide", spy)
    script = [{"t": 1.0, "accel": 1.0, "for": 3.0}]
    scn = _corpus_with_script("lc-rear-yields-gap-follow-decel", "qp1", script)
    res, tr = run(rp, scn, controller)
    assert seen and all(f == frozenset({"qp1"}) for f in seen)
    v = tr.v["qp1"]
    assert v[4.0] - v[1.0] == pytest.approx(3.0, abs=1e-6)
    for k in range(11, 41):
        assert v[k / 10] - v[(k - 1) / 10] == pytest.approx(0.1, abs=1e-9), k
    assert res["path"], res
