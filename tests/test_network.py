"""The SPEC §1 network as SUMO builds it, and the SPEC x <-> SUMO lane mapping."""

from __future__ import annotations

import math
from concurrent.futures import ThreadPoolExecutor
from fractions import Fraction
from pathlib import Path

import pytest
from mergeproof.scenarios.network import build_network, float_at_most, geometry
from mergeproof.scenarios.replay_sumo import routes_xml
from mergeproof.scenarios.scenario import load
from mergeproof.strategies.params import DEFAULT

SAMPLES = [
    ("ramp", -400.0), ("ramp", -123.4), ("ramp", 0.0), ("ramp", 0.5), ("ramp", 200.0),
    ("outer", -1000.0), ("outer", -0.25), ("outer", 0.0), ("outer", 99.0), ("outer", 200.0),
    ("outer", 200.5), ("outer", 700.0), ("inner", -999.0), ("inner", 150.0), ("inner", 650.0),
]  # fmt: skip


@pytest.mark.parametrize("lane,x", SAMPLES)
def test_mapping_round_trip(lane: str, x: float) -> None:
    geo = geometry(DEFAULT)
    assert geo.from_sumo(*geo.to_sumo(lane, x)) == (lane, pytest.approx(x, abs=1e-9))


def test_logical_lanes() -> None:
    geo = geometry(DEFAULT)
    assert geo.to_sumo("ramp", 10.0) == ("merge_0", 10.0)
    assert geo.to_sumo("outer", 10.0) == ("merge_1", 10.0)
    assert geo.to_sumo("inner", 10.0) == ("merge_2", 10.0)
    assert geo.to_sumo("inner", -10.0) == ("main_in_1", 990.0)
    assert geo.to_sumo("ramp", -10.0) == ("ramp_0", 390.0)
    assert geo.route("ramp", -10.0) == ("ramp", "merge", "main_out")
    assert geo.route("outer", 300.0) == ("main_out",)


@pytest.fixture(scope="module")
def sumo_net():
    """The default network loaded in libsumo (shared with other modules' process)."""
    import libsumo

    net = build_network(DEFAULT)
    opts = ["-n", str(net), "--no-step-log", "true", "--no-warnings", "true"]
    started = not libsumo.isLoaded()
    if started:
        libsumo.start(["sumo", *opts])
    else:
        libsumo.load(opts)
    yield libsumo
    if started:
        libsumo.close()


@pytest.mark.sumo
def test_lengths_and_permissions(sumo_net) -> None:
    lane = sumo_net.lane
    L_b = float(DEFAULT.L_b)
    assert abs(lane.getLength("merge_0") - L_b) <= 1e-6  # the acceleration lane
    expected = {
        "ramp_0": 400.0, "main_in_0": 1000.0, "main_in_1": 1000.0, "merge_1": L_b, "merge_2": L_b,
        "main_out_0": 700.0 - L_b, "main_out_1": 700.0 - L_b,
    }  # fmt: skip
    for lid, length in expected.items():
        assert abs(lane.getLength(lid) - length) <= 1e-6, lid
    for lid in ("main_in_1", "merge_2", "main_out_1"):
        assert "truck" in lane.getDisallowed(lid)
        assert "passenger" not in lane.getDisallowed(lid)
    for lid in ("ramp_0", "main_in_0", "merge_0", "merge_1", "main_out_0"):
        assert "truck" not in lane.getDisallowed(lid)
    assert lane.getLinks("merge_0") == ()  # dead end: no onward connection
    assert [link[0] for link in lane.getLinks("ramp_0")] == ["merge_0"]
    assert lane.getMaxSpeed("ramp_0") == pytest.approx(float(DEFAULT.v_ramp), abs=0.01)


@pytest.mark.sumo
@pytest.mark.parametrize("lane_name,x", SAMPLES)
def test_mapping_lands_on_sumo_lanes(sumo_net, lane_name: str, x: float) -> None:
    geo = geometry(DEFAULT)
    lid, pos = geo.to_sumo(lane_name, x)
    assert 0.0 <= pos <= sumo_net.lane.getLength(lid) + 1e-9


@pytest.mark.sumo
def test_override_and_atomic_build(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import libsumo

    monkeypatch.setenv("MERGEPROOF_CACHE", str(tmp_path))
    P = DEFAULT.with_overrides({"L_b": 150})
    # Concurrent builders of one network all get the same, complete file.
    with ThreadPoolExecutor(4) as pool:
        nets = list(pool.map(lambda _: build_network(P), range(4)))
    assert len(set(nets)) == 1 and nets[0].is_file()
    assert [p.name for p in tmp_path.iterdir()] == [nets[0].parent.name]  # no temp dirs left
    assert build_network(P) == nets[0]
    opts = ["-n", str(nets[0]), "--no-step-log", "true", "--no-warnings", "true"]
    started = not libsumo.isLoaded()
    libsumo.start(["sumo", *opts]) if started else libsumo.load(opts)
    try:
        assert abs(libsumo.lane.getLength("merge_0") - 150.0) <= 1e-6
        assert abs(libsumo.lane.getLength("main_out_0") - 550.0) <= 1e-6
    finally:
        if started:
            libsumo.close()


def test_speed_caps_round_down() -> None:
    """float(250/9) is above v_max: every vType's maxSpeed is the float just below (a
    vehicle at it stays inside the domain, v <= v_max exactly).  netconvert writes the
    lane limit as 27.78, so the vType's cap is the one that binds."""
    v = DEFAULT.v_max
    f = float_at_most(v)
    assert Fraction(f) <= v < Fraction(math.nextafter(f, math.inf))
    assert Fraction(float(v)) > v  # the rounding that sent experiment decisions out of the domain
    assert float_at_most(Fraction(25)) == 25.0
    scn = load(Path(__file__).resolve().parent.parent / "scenarios" / "corpus" / "adjust-p.json")
    xml = routes_xml(scn, DEFAULT, geometry(DEFAULT))
    assert f'maxSpeed="{f!r}"' in xml and f'maxSpeed="{float(v)!r}"' not in xml
