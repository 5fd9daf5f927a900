"""The paper's experiment: metric functions (Eq 33–36, CI), demand, and ``--quick`` end to end."""

from __future__ import annotations

import json
import math
from argparse import Namespace
from pathlib import Path
from typing import Any

import pytest
from mergeproof.scenarios import reproduce
from mergeproof.scenarios.errors import InputError
from mergeproof.scenarios.experiment import (
    SHIELD_REASONS,
    RunSpec,
    crossing,
    free_flow_time,
    mean_delay,
    mean_speed,
    section,
)
from mergeproof.scenarios.reproduce import ci95, improvement
from mergeproof.scenarios.reproduce_rows import split_merges
from mergeproof.scenarios.reproduce_stats import both_readings, fieller95, ratio_ci95, ratio_improvement
from mergeproof.scenarios.traffic import TRUCK_SHARE, Demand, departures
from mergeproof.verify.cli import main

# --- metrics on hand-computed numbers ------------------------------------------------------


def test_free_flow_time_eq34() -> None:
    # t_min = L / v_free: 1550 m at 100 km/h = 55.8 s.
    assert free_flow_time([(1550.0, 100 / 3.6)]) == pytest.approx(55.8)
    # Ramp section: 350 m at 60 km/h (21 s) + 650 m at 100 km/h (23.4 s).
    x_in, segs = section("ramp")
    assert x_in == -350.0
    assert free_flow_time(segs) == pytest.approx(44.4)
    assert free_flow_time(section("main")[1]) == pytest.approx(55.8)


def test_mean_delay_eq33() -> None:
    # (60 − 55.8 + 58 − 55.8) / 2 = 3.2
    assert mean_delay([60.0, 58.0], 55.8) == pytest.approx(3.2)
    assert math.isnan(mean_delay([], 55.8))


def test_mean_speed_eq35() -> None:
    assert mean_speed([20.0, 25.0, 30.0]) == pytest.approx(25.0)
    assert math.isnan(mean_speed([]))


def test_crossing_interpolates_within_the_step() -> None:
    # 99 → 101 m during the step ending at 10.0 s: the 100 m line at 9.95 s.
    assert crossing(10.0, 0.1, 99.0, 101.0, 100.0) == pytest.approx(9.95)
    assert crossing(10.0, 0.1, 100.0, 101.0, 100.0) is None  # crossed in an earlier step
    assert crossing(10.0, 0.1, 98.0, 100.0, 100.0) == pytest.approx(10.0)


def test_improvement_eq36() -> None:
    assert improvement(4.0, 1.0) == pytest.approx(75.0)
    assert improvement(3.59, 0.97) == pytest.approx(72.98, abs=0.01)  # paper, Table 2 row 1
    assert improvement(20.0, 25.0, higher_is_better=True) == pytest.approx(25.0)
    assert math.isnan(improvement(0.0, 1.0))
    assert math.isnan(improvement(math.nan, 1.0))


def test_ci95_t_interval() -> None:
    # mean 2, s = 1, n = 3: 2 ± 4.303 / √3
    lo, hi = ci95([1.0, 2.0, 3.0])  # type: ignore[misc]
    half = 4.303 / math.sqrt(3)
    assert lo == pytest.approx(2 - half) and hi == pytest.approx(2 + half)
    # n = 5: t_{0.975, 4} = 2.776; NaNs are skipped.
    lo, hi = ci95([10.0, 12.0, 14.0, 16.0, 18.0, math.nan])  # type: ignore[misc]
    half = 2.776 * math.sqrt(10.0) / math.sqrt(5)
    assert (lo, hi) == (pytest.approx(14 - half), pytest.approx(14 + half))
    assert ci95([5.0]) is None


def test_ratio_of_means_eq36() -> None:
    # means 51 and 7: I = (1 − 7/51)·100 = 86.27 %, while the per-seed rates −100 % and 90 %
    # average to −5 %: the two readings of Eq (36) differ where the seeds differ.
    nc, pc = [2.0, 100.0], [4.0, 10.0]
    assert ratio_improvement(nc, pc) == pytest.approx(100.0 * (1 - 7 / 51))
    b = both_readings(nc, pc)
    assert b["per_seed_mean"] == pytest.approx(-5.0) and b["ratio_of_means"] == pytest.approx(86.27)
    # speeds: (mean_pc / mean_nc − 1)·100 = (7/51 − 1)·100
    assert ratio_improvement(nc, pc, higher_is_better=True) == pytest.approx(100.0 * (7 / 51 - 1))
    # pairs with a NaN are left out of both means
    assert ratio_improvement([2.0, math.nan, 100.0], [4.0, 1.0, 10.0]) == pytest.approx(100.0 * (1 - 7 / 51))


def test_fieller_interval_by_hand() -> None:
    # x = nc constant (s_xx = s_xy = 0): Fieller reduces to ȳ/x̄ ± t s_y / (√K x̄).
    # ȳ = 2, x̄ = 4, s_y = 1, K = 3, t = 4.303: 0.5 ± 4.303 / (√3 · 4) = 0.5 ± 0.62108.
    half = 4.303 / (math.sqrt(3) * 4)
    lo, hi = fieller95([4.0, 4.0, 4.0], [1.0, 2.0, 3.0])  # type: ignore[misc]
    assert (lo, hi) == (pytest.approx(0.5 - half), pytest.approx(0.5 + half))
    # Through Eq (36): delays [(1 − hi)·100, (1 − lo)·100] = [−12.108, 112.108] around I = 50;
    # speeds [(lo − 1)·100, (hi − 1)·100] = [−112.108, 12.108] around I = −50.
    d = ratio_ci95([4.0, 4.0, 4.0], [1.0, 2.0, 3.0])
    v = ratio_ci95([4.0, 4.0, 4.0], [1.0, 2.0, 3.0], higher_is_better=True)
    assert d == [pytest.approx(-12.108, abs=1e-3), pytest.approx(112.108, abs=1e-3)]
    assert v == [pytest.approx(-112.108, abs=1e-3), pytest.approx(12.108, abs=1e-3)]
    # pc exactly proportional to nc (pc = nc / 2): no residual variance, the interval is the point.
    # With x̄ = 11, s_xx = 1, s_xy = 0.5, s_yy = 0.25 the discriminant is 0 and R = 0.5 twice.
    lo, hi = fieller95([10.0, 11.0, 12.0], [5.0, 5.5, 6.0])  # type: ignore[misc]
    assert lo == pytest.approx(0.5, abs=1e-6) and hi == pytest.approx(0.5, abs=1e-6)
    # x̄ = 2 with s_x = 1 over 3 seeds is not significantly non-zero (a = 4 − 4.303²/3 < 0): unbounded.
    assert fieller95([1.0, 2.0, 3.0], [0.5, 1.0, 1.5]) is None
    assert fieller95([5.0], [1.0]) is None and both_readings([5.0], [1.0])["ratio_ci95"] is None
    # The per-seed reading of both_readings is the old t-interval of the per-seed rates.
    b = both_readings([4.0, 4.0, 4.0], [1.0, 2.0, 3.0])
    per = ci95([75.0, 50.0, 25.0])
    assert b["per_seed_ci95"] == [round(per[0], 2), round(per[1], 2)]  # type: ignore[index]


def test_demand_deterministic_and_trucks_outer_only() -> None:
    d = Demand(1800, 600, 3600.0, seed=3)
    a, b = departures(d), departures(d)
    assert a == b
    assert departures(Demand(1800, 600, 3600.0, seed=4)) != a
    main = [x for x in a if x.origin == "main"]
    ramp = [x for x in a if x.origin == "ramp"]
    assert all(x.lane == 0 for x in main if x.vtype == "CAT")  # trucks never on the inner lane
    for lane in (0, 1):
        n = sum(1 for x in main if x.lane == lane)
        assert 1650 <= n <= 1950  # 1800 veh/h/lane for one hour
    assert 480 <= len(ramp) <= 700  # 600 veh/h from t = 60 s
    share = sum(1 for x in main if x.vtype == "CAT") / len(main)
    assert 0.16 <= share <= 0.24


# --- ``--truck-share`` and the runs of a reproduction ---------------------------------------


@pytest.mark.parametrize("bad", ["0.7", "-0.1", "abc", "nan", "inf", ""])
def test_truck_share_rejected_in_one_line(bad: str, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(InputError):
        reproduce.truck_share(bad)
    assert main(["reproduce", "--quick", "--truck-share", bad]) == 2
    out = capsys.readouterr()
    assert out.out == ""
    lines = out.err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("mergeproof: error: --truck-share: ")
    assert "[0, 0.5]" in lines[0]


def test_truck_share_accepted() -> None:
    assert reproduce.truck_share(None) == TRUCK_SHARE == 0.2
    assert reproduce.truck_share("0") == 0.0 and reproduce.truck_share("0.5") == 0.5
    assert reproduce.truck_share("0.35") == 0.35


def _keys(specs: list[Any]) -> list[tuple[Any, ...]]:
    return [(s.mainline, s.ramp, s.strategy, s.seed, s.truck_share) for s in specs]


@pytest.mark.parametrize("share", [0.2, 0.3])
def test_specs_main_floor_and_sensitivity(share: float) -> None:
    cfg = reproduce.config(False, None, share)
    todo = reproduce.specs(cfg)
    keys = _keys(todo)
    assert len(keys) == len(set(keys))  # every run once
    for m_, r_ in cfg.combos:
        for seed in range(cfg.seeds):
            assert (m_, r_, "none", seed, share) in keys and (m_, r_, "preemptive", seed, share) in keys
    floors = sorted(k for k in keys if k[1] == 0)
    assert floors == sorted((m, 0, "none", s, share) for m in (1000, 1400, 1800) for s in range(cfg.seeds))
    m, r = cfg.sens_combo
    for f in cfg.sens_shares:
        for seed in range(cfg.sens_seeds):
            for st in ("none", "preemptive"):
                assert (m, r, st, seed, f) in keys
    extra = {f for f in cfg.sens_shares if f != share}
    n_sens = len(extra) * cfg.sens_seeds * 2
    assert len(keys) == 9 * 2 * cfg.seeds + 3 * cfg.seeds + n_sens
    assert all(s.ssm == (s.seed < cfg.ssm_seeds and s.ramp > 0) for s in todo)
    assert all((s.warmup, s.duration) == (cfg.warmup, cfg.duration) == (300.0, 900.0) for s in todo)
    assert sum(s.trace for s in todo) == 4  # Fig. 9–12: two combinations × two strategies, seed 0


def test_merges_split_by_path() -> None:
    paths = {"gap.accept": 5, "cav.ramp_adjust": 3, "lc.direct/gap.ok": 2}
    assert split_merges(paths) == {"cooperative": 5, "gap_accept": 5}
    assert split_merges({}) == {"cooperative": 0, "gap_accept": 0}


# --- ``--quick`` end to end ------------------------------------------------------------------


@pytest.fixture(scope="module")
def quick(tmp_path_factory: pytest.TempPathFactory) -> tuple[int, dict[str, Any], Path]:
    out = tmp_path_factory.mktemp("paper-quick")
    mp = pytest.MonkeyPatch()
    mp.setattr(reproduce, "QUICK_DIR", out)
    try:
        rc = reproduce.run(Namespace(quick=True, seeds=None, json=False))
    finally:
        mp.undo()
    return rc, json.loads((out / "table2.json").read_text(encoding="utf-8")), out


@pytest.mark.sumo
def test_quick_format_and_measurements(quick: tuple[int, dict[str, Any], Path]) -> None:
    rc, doc, out = quick
    assert rc in (0, 1)
    assert doc["format"] == "mergeproof.table2/1"
    assert {"seeds", "duration_s", "warmup_s", "truck_share", "rows", "paper"} <= doc.keys()
    assert doc["seeds"] == 1 and doc["truck_share"] == 0.2
    assert len(doc["rows"]) == 9
    for row in doc["rows"]:
        for key in ("mainline_delay", "ramp_delay", "mainline_speed", "ramp_speed", "fuel"):
            assert {"none", "preemptive", "improvement", "ci95"} <= row[key].keys()
        assert set(row["collisions"]) == {"none", "preemptive"}
        for extra in ("emergency_braking", "throughput", "insertion_backlog", "mainline_timeLoss", "control"):
            assert extra in row
        # The demand really is inserted: nothing left pending, departures hardly delayed.
        for st in ("none", "preemptive"):
            b = row["insertion_backlog"][st]
            assert b["pending_end"] <= 0.02 * b["expected"]
            assert (b["main_departDelay_mean"] or 0.0) < 2.0
        # Delays finite where vehicles were measured (uncontrolled: always).
        d = row["mainline_delay"]
        assert d["none"] is not None and math.isfinite(d["none"]) and d["none"] > -5.0
        assert d["preemptive"] is not None and math.isfinite(d["preemptive"])
        assert row["ramp_delay"]["none"] is not None
        assert row["collisions"]["none"] == 0
        # The shield's interventions by reason and the decisions outside the domain.
        k = row["control"]
        assert list(k["shield"]) == list(SHIELD_REASONS)
        assert 0 <= k["out_of_domain"] <= k["decisions"]
        assert 0 <= k["adopted_out_of_domain"] <= min(k["adopted"], k["out_of_domain"])
    text = (out / "README.md").read_text(encoding="utf-8")
    assert "## The shield and the proofs' domain" in text
    for stale in ("_gap_accept", "LC2013 (forced release)", "merged plan / gap / LC2013", "hand-written"):
        assert stale not in text
    for row in doc["rows"]:
        k = row["control"]
        assert f"| {k['out_of_domain']} / {k['decisions']} |" in text
    assert (out / "README.md").is_file() and (out / "fig14_mainline_delay.png").is_file()


@pytest.mark.sumo
def test_quick_no_collision_under_preemptive(quick: tuple[int, dict[str, Any], Path]) -> None:
    rc, doc, _ = quick
    assert sum(row["collisions"]["preemptive"] for row in doc["rows"]) == 0
    assert rc == 0


@pytest.mark.sumo
def test_quick_new_fields(quick: tuple[int, dict[str, Any], Path]) -> None:
    """Eq (36) both ways, the floor, total delay, braking, conflicts, merges and sensitivity."""
    _, doc, out = quick
    assert doc["ssm_seeds"] == 1 and set(doc["decel_limits"]) == {"CAV", "CAT"}
    text = (out / "README.md").read_text(encoding="utf-8")
    for row in doc["rows"]:
        for key in ("mainline_delay", "ramp_delay", "mainline_speed", "throughput"):
            imp = row[key]["improvement"]
            assert set(imp) == {"per_seed_mean", "per_seed_ci95", "ratio_of_means", "ratio_ci95"}
            if imp["per_seed_mean"] is not None:  # one seed: both readings are the same rate
                assert imp["ratio_of_means"] == pytest.approx(imp["per_seed_mean"], abs=0.01)
        # The floor has the same mainline vehicles and no ramp: a ramp can only add mainline delay.
        f = row["floor"]
        assert f["seeds"] == 1 and f["mainline_delay"] is not None
        assert f["mainline_delay"] <= row["mainline_delay"]["none"] + 0.05
        assert f"| {row['mainline']} | {row['ramp']} | {f['mainline_delay']:.2f} |" in text
        for st in ("none", "preemptive"):
            t = row["total_delay"][st]
            assert t["main"]["measured"] == row["measured_vehicles"][st]["main"]
            assert t["main"]["delay"] == pytest.approx(row["mainline_delay"][st], abs=2e-3)
            unserved = t["main"]["unserved"] + t["ramp"]["unserved"]
            assert unserved <= row["insertion_backlog"][st]["pending_end"]
            h = row["hard_braking"][st]
            assert h["controlled"] + h["other"] == row["emergency_braking"][st]
            c = row["ssm_conflicts"][st]
            assert c["seeds"] == 1 and c["conflicts"] == c["controlled"] + c["other"]
            r = row["ramp_stops"][st]
            assert 0 <= r["with_gap_vehicles"] <= r["vehicles"]
            assert 0.0 <= r["with_gap_seconds"] <= r["seconds"]
        assert sum(row["merges"].values()) == row["control"]["merged_plan"]  # every merge by its path
    sens = doc["sensitivity"]
    assert [s["truck_share"] for s in sens] == [0.0, 0.2, 0.4]
    (mid,) = [r for r in doc["rows"] if (r["mainline"], r["ramp"]) == (1400, 500)]
    # The 0.2 row reuses the main table's runs (seed 0 here).
    assert sens[1]["mainline_delay"]["none"] == mid["mainline_delay"]["none"]
    assert sens[1]["merges"] == mid["merges"]
    assert sens[0]["mainline_delay"]["none"] != sens[2]["mainline_delay"]["none"]  # other vehicles
    if any(row["ramp_stops"][st]["vehicles"] for row in doc["rows"] for st in ("none", "preemptive")):
        assert "## Ramp vehicles at rest on the acceleration lane" in text
    for title in ("## Truck-share sensitivity", "## Total delay", "## Merges by case path", "## Safety"):
        assert title in text
    lo = min(p["preemptive"] for p in doc["paper"]["mainline_delay"])
    assert f"({lo:.2f}–" in text  # the paper's preemptive delays set against the floor


@pytest.mark.sumo
def test_another_controller_plans_in_the_worker_processes(monkeypatch: pytest.MonkeyPatch) -> None:
    # ``reproduce --controller``: the spec string travels with each unit to the workers,
    # which resolve it there; the table names it and the module's hash.
    gm = "examples.gap_merger:CONTROLLER"
    monkeypatch.syspath_prepend(str(Path(__file__).resolve().parents[1]))
    todo = [RunSpec(1000, 300, "preemptive", seed, 30.0, 60.0) for seed in (1, 2)]
    out = reproduce.execute(todo, workers=2, progress=False, controller=gm)
    assert [r["spec"]["seed"] for r in out] == [1, 2]
    assert sum(r["control"]["merged_paths"].get("take_gap", 0) for r in out) > 0
    assert all("lc.direct" not in r["control"]["merged_paths"] for r in out)  # not reference's cases
    version = reproduce.controller_version(gm)
    assert version["spec"] == gm and len(version["module_sha256"]) == 16
    assert "module_sha256" not in reproduce.controller_version()


def test_stops_table_only_with_the_field() -> None:
    """A table2 from before ``ramp_stops`` gets no stops table, not an empty one."""
    from mergeproof.scenarios.reproduce_tables import stops_table

    zero = {"vehicles": 0, "seconds": 0.0, "with_gap_vehicles": 0, "with_gap_seconds": 0.0}
    some = {"vehicles": 3, "seconds": 12.5, "with_gap_vehicles": 1, "with_gap_seconds": 0.4}
    assert stops_table({"rows": [{"mainline": 1000, "ramp": 300}]}) == []
    lines = stops_table({"rows": [{"mainline": 1000, "ramp": 300,
                                   "ramp_stops": {"none": zero, "preemptive": some}}]})
    assert lines[-1] == "| 1000 | 300 | 0 / 0.0 s | 3 / 12.5 s | 0 / 0.0 s | 1 / 0.4 s |"
