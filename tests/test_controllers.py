"""The controllers on the regression corpus and on hand-made states (no SUMO).

Paths are pinned per corpus file; the reference plans are checked by the plan check of
``strategies.safety`` evaluated exactly (ExactArith over the files' decimals); the
paper's Eq (9) is shown to miss S_safe exactly.
"""

from __future__ import annotations

import json
from dataclasses import replace
from fractions import Fraction as F
from pathlib import Path

import pytest
from mergeproof.scenarios.replay import merge_state
from mergeproof.scenarios.scenario import Scenario, load
from mergeproof.strategies.accept import wait_at
from mergeproof.strategies.arith import FLOAT, ExactArith, Interval
from mergeproof.strategies.cases import Ctx, plan_for
from mergeproof.strategies.controllers import fallback, plan
from mergeproof.strategies.params import DEFAULT as P
from mergeproof.strategies.safety import failing, floor_waived, traffic_conditions
from mergeproof.strategies.shield import room_spacing
from mergeproof.strategies.state import MergeState, Vehicle, candidates, neighbourhood, ramp_arrival

CORPUS = Path(__file__).resolve().parents[1] / "scenarios" / "corpus"
EX = ExactArith()

LC, NL, OK = "lc.direct", "gap.no_leader", "gap.ok"
# file -> (reference path, paper path), as computed by strategies.controllers.plan over floats
PATHS: dict[str, tuple[tuple[str, ...], tuple[str, ...]]] = {
    "adjust-p": (("adjust.p",), ("lc.rear_yields", NL)),
    "catcat-ramp-adjust": (("catcat.ramp_adjust",), ("catcat.ramp_adjust",)),
    "catcat-ramp-adjust-follow-decel": (("catcat.ramp_adjust", "ramp.follow_decel"), ("catcat.ramp_adjust",)),
    "cav-ramp-adjust": (("cav.ramp_adjust",), ("cav.ramp_adjust",)),
    "cav-ramp-adjust-follow-decel": (("cav.ramp_adjust", "ramp.follow_decel"), ("cav.ramp_adjust",)),
    "fallback": (("fallback",), ("ramp.adjust",)),
    "gap-accept": (("gap.accept",), (LC, NL)),
    "lc-direct-gap-both": ((LC, "gap.both"), (LC, "gap.follow_decel")),
    "lc-direct-gap-follow-decel": ((LC, "gap.follow_decel"), (LC, OK)),
    "lc-direct-gap-lead-accel": ((LC, "gap.lead_accel"), ("ramp.adjust",)),
    "lc-direct-gap-no-leader": ((LC, NL), (LC, NL)),
    "lc-direct-gap-no-leader-follow-decel": ((LC, NL, "gap.follow_decel"), ("ramp.adjust",)),
    "lc-direct-gap-ok": ((LC, OK), (LC, OK)),
    "lc-front-speeds-gap-lead-accel": (("lc.front_speeds", "gap.lead_accel"), ("ramp.adjust",)),
    "lc-front-speeds-gap-ok": (("lc.front_speeds", OK), ("lc.front_speeds", OK)),
    "lc-rear-yields-gap-follow-decel": (("lc.rear_yields", "gap.follow_decel"), (LC, "gap.lead_accel")),
    "lc-rear-yields-gap-ok": (("lc.rear_yields", OK), ("lc.rear_yields", OK)),
    "ramp-adjust": (("ramp.adjust",), ("ramp.adjust",)),
    "ramp-adjust-follow-decel": (("ramp.adjust", "ramp.follow_decel"), ("catcat.ramp_adjust",)),
}

SPEC_CASE_IDS = {
    "lc.direct", "lc.rear_yields", "lc.front_speeds", "gap.ok", "gap.no_leader", "gap.lead_accel",
    "gap.follow_decel", "gap.both", "adjust.p", "ramp.adjust", "ramp.follow_decel", "catcat.ramp_adjust",
    "cav.ramp_adjust", "gap.accept", "fallback",
}


def corpus_files() -> list[Path]:
    return sorted(CORPUS.glob("*.json"))


def state(scn: Scenario, exact: bool = False) -> MergeState:
    num = (lambda x: F(str(x))) if exact else float
    vs = [Vehicle(v.id, v.type, v.lane, num(v.x), num(v.v)) for v in scn.vehicles]
    return merge_state(scn.target, vs, scn.world())


def test_corpus_is_the_table() -> None:
    assert sorted(p.stem for p in corpus_files()) == sorted(PATHS)


def test_every_case_id_is_reached_by_reference() -> None:
    reached = {c for ref, _ in PATHS.values() for c in ref}
    assert reached == SPEC_CASE_IDS
    # and several files where paper takes reference's path
    assert sum(ref == pap for ref, pap in PATHS.values()) >= 5


@pytest.mark.parametrize("path", corpus_files(), ids=lambda p: p.stem)
def test_corpus_paths(path: Path) -> None:
    scn = load(path)
    ref, pap = PATHS[path.stem]
    assert scn.name == path.stem and scn.horizon <= 40
    assert plan(state(scn), "reference", scn.world(), FLOAT).path == ref
    assert plan(state(scn), "paper", scn.world(), FLOAT).path == pap
    # the description records the same paths
    assert f"reference path: {json.dumps(list(ref))}" in scn.description
    assert f"paper path: {json.dumps(list(pap))}" in scn.description
    # small scenarios with 2-decimal numbers
    assert len(scn.vehicles) <= 8
    for v in scn.vehicles:
        assert round(v.x, 2) == v.x and round(v.v, 2) == v.v


@pytest.mark.parametrize("path", corpus_files(), ids=lambda p: p.stem)
def test_corpus_reference_plan_passes_exact_check(path: Path) -> None:
    scn = load(path)
    P_s = scn.world()
    pl = plan(state(scn, exact=True), "reference", P_s, EX)
    assert pl.path == PATHS[path.stem][0]
    assert pl.feasible and pl.vehicles
    assert failing(EX, P_s, pl) == []
    # the check is not vacuous: with a gap demand no plan can meet, R's gaps fail
    # (fallback plans have only R; gap.accept's gaps are to traffic outside the plan)
    huge = replace(P_s, plan_margin=F(10**4))
    if pl.path == ("gap.accept",):
        names = [n for n, c in traffic_conditions(EX, huge, pl, state(scn, exact=True)) if not c]
        outer = {f"traffic:outer:R~{v.id}" for v in scn.vehicles if v.lane == "outer"}
        assert outer and outer <= set(names), names
    elif pl.path != ("fallback",):
        gaps = [n for n in failing(EX, huge, pl) if n.startswith("gap:")]
        assert any("R" in n.split(":")[2].split("->") for n in gaps), gaps  # R's merge gap is checked


# --------------------------------------------------------------------------------------
# paper defect: Eq (9) gives p−1 the "acceleration" ΔS / t_r


def eq9_state(x_R: F) -> tuple[MergeState, F]:
    """R (CAT, 16 m/s) at x_R merging at p's 18 m/s; p−1 (CAV, 18 m/s) placed so that at
    original speed it is 0.5 m short ... S_{p−1|R} = 1/2 at t_merge; no inner traffic: lc.direct."""
    R = Vehicle("R", "CAT", "ramp", x_R, F(16))
    _, t_r, x_m = ramp_arrival(EX, P, R, EX.num(18))
    x_pm1 = x_m.lo + 5 + F(1, 2) - 18 * t_r.lo  # Eq (8): S_{p−1|R} = 1/2
    p = Vehicle("p", "CAV", "outer", x_pm1 - 20, F(18))
    pm1 = Vehicle("pm1", "CAV", "outer", x_pm1, F(18))
    return MergeState(R, (p, pm1), ()), t_r.lo


#: What reference plans R (CAT) behind p−1 (CAV) to at 18 m/s (Ref-14).
REF_SPACING = P.plan_margin + room_spacing(EX, P, "CAT", "CAV", EX.num(18)).lo


def gap_at_merge(pl, ar=EX) -> F:
    t = pl.merge_time
    lead, R = pl.vehicle("pm1").traj, pl.vehicle("R").traj
    g = lead.position(ar, t) - 5 - R.position(ar, t)
    assert isinstance(g, Interval) and g.point
    return g.lo


def plans(st: MergeState):
    nb = neighbourhood(st, next(v for v in st.outer if v.id == "p"))
    out = {}
    for c in ("paper", "reference"):
        x = Ctx(EX, P, c, c == "reference")
        out[c] = plan_for(x, nb)
        assert out[c].path == ("lc.direct", "gap.lead_accel")
    return out


def test_eq9_short_merge_gives_less_than_delta_s() -> None:
    st, t_r = eq9_state(F(-5))
    assert t_r == F(5, 16) + F(4, 3) and t_r < 2
    pl = plans(st)
    dS = P.S_safe - F(1, 2)
    # paper: p−1 gains a t_r²/2 = ΔS t_r / 2 < ΔS, so R merges closer than S_safe
    assert gap_at_merge(pl["paper"]) == F(1, 2) + dS * t_r / 2
    assert gap_at_merge(pl["paper"]) < P.S_safe
    assert failing(EX, P, pl["paper"])  # paper's plan breaks the plan check
    # reference (Ref-4: a = 2 ΔS' / t_r², ΔS' to its spacing) meets that spacing exactly:
    # Room_ρ for a CAT behind a CAV at 18 m/s (Ref-14), far more than S_safe
    assert gap_at_merge(pl["reference"]) == REF_SPACING > P.S_safe + 8


def test_eq9_long_merge_overshoots_delta_s() -> None:
    st, t_r = eq9_state(F(-40))
    assert t_r == F(5, 2) + F(4, 3) and t_r > 2
    pl = plans(st)
    dS = P.S_safe - F(1, 2)
    # the printed formula's distance is ΔS t_r / 2, not ΔS: here more than asked for
    assert gap_at_merge(pl["paper"]) == F(1, 2) + dS * t_r / 2 > P.S_safe
    assert gap_at_merge(pl["reference"]) == REF_SPACING
    a_paper = pl["paper"].vehicle("pm1").traj.segments[0][1]
    assert a_paper == EX.num(dS / t_r)  # m/s used as m/s²


# --------------------------------------------------------------------------------------
# fallback


def rest_point(pl) -> tuple[F, F]:
    """(x at rest, largest deceleration) of the single fallback trajectory, exactly."""
    vp = pl.vehicle("R")
    segs = vp.traj.segments
    ps = vp.traj.pieces(EX)
    assert ps[-1].v.lo == 0 and ps[-1].v.point and ps[-1].a.lo == 0
    return ps[-1].x.lo, max(-a.lo for _, a in segs)


@pytest.mark.parametrize("vtype", ["CAV", "CAT"])
@pytest.mark.parametrize("x, v", [(F(-150), F(16)), (F(-30), F(20)), (F(100), F(12)), (F(150), F(16))])
def test_fallback_comes_to_rest_before_lane_end(vtype: str, x: F, v: F) -> None:
    pl = fallback(EX, P, Vehicle("R", vtype, "ramp", x, v))
    assert pl.path == ("fallback",) and pl.feasible
    x_rest, decel = rest_point(pl)
    b_max, stop, end = P.types[vtype].decel, wait_at(P, vtype), P.L_b - P.fallback_stop
    assert 0 < decel <= b_max
    if x >= stop:  # past the lane start already (a plan handed back): on before L_b
        assert decel == max(P.fallback_decel, v * v / (2 * (end - x))) and x_rest <= end
    elif x + v * v / (2 * b_max) <= stop:
        assert x_rest == stop  # at the lane start, the whole lane ahead for gap.accept
    else:
        assert decel == b_max and x_rest == x + v * v / (2 * b_max)  # already too close
    if x + v * v / (2 * P.fallback_decel) <= max(stop, end if x >= stop else stop):
        assert decel == P.fallback_decel  # comfortable when there is room
    assert failing(EX, P, pl) == []


def test_a_waiting_ramp_vehicle_can_still_merge() -> None:
    # At rest where fallback leaves it, R on an empty road takes gap.accept within the lane.
    for vtype in ("CAV", "CAT"):
        R = Vehicle("R", vtype, "ramp", wait_at(P, vtype), F(0))
        pl = plan(MergeState(R, (), ()), "reference", P, EX)
        assert pl.path == ("gap.accept",) and pl.v_merge.lo == pl.v_merge.hi == P.v_min
        assert pl.merge_x.hi + P.v_min * P.step + P.v_min ** 2 / (2 * P.types[vtype].decel) <= P.L_b
        # Past that point Eq (15)'s v_min is out of reach (Ref-17): R restarts below v_min,
        # still able to stop before L_b after a refused entry; at the very end it cannot.
        t = P.types[vtype]
        reach = P.L_b - (P.v_min ** 2 / (2 * t.accel) + P.v_min * P.step + P.v_min ** 2 / (2 * t.decel))
        late = Vehicle("R", vtype, "ramp", reach + 1, F(0))
        assert floor_waived(EX, P, vtype, late.x, late.v)
        pl = plan(MergeState(late, (), ()), "reference", P, EX)
        assert pl.path == ("gap.accept",) and EX.lt(pl.v_merge, EX.num(P.v_min))
        b = P.types[vtype].decel
        assert EX.le(pl.merge_x + pl.v_merge * EX.num(P.step) + pl.v_merge * pl.v_merge * EX.num(1 / (2 * b)),
                     EX.num(P.L_b))
        crawl = plan(MergeState(Vehicle("R", vtype, "ramp", P.L_b - 1, F(0)), (), ()), "reference", P, EX)
        assert crawl.path == ("gap.accept",) and EX.lt(crawl.v_merge, EX.num(2))  # creeps in at the end
        end = Vehicle("R", vtype, "ramp", P.L_b - P.plan_margin / 2, F(0))  # no room left to merge
        assert plan(MergeState(end, (), ()), "reference", P, EX).path == ("fallback",)
        assert not floor_waived(EX, P, vtype, wait_at(P, vtype), F(0))


@pytest.mark.parametrize("vtype", ["CAV", "CAT"])
@pytest.mark.parametrize("x, v", [(F(-239), F(1)), (F(-61), F(1)), (F(-392), F(0)), (F(-300), P.v_ramp)])
def test_a_slow_ramp_vehicle_upstream_speeds_up_at_once(vtype: str, x: F, v: F) -> None:
    # Ref-18: Eq (19)'s nominal run kept v_0 to the lane, so an R crawling at 1 m/s 239 m
    # upstream merged at t = 249 s.  Now it speeds up to v_ramp (or as far as the room
    # allows) from t = 0, and only an R already at v_ramp keeps it.
    R = Vehicle("R", vtype, "ramp", x, v)
    pl = plan(MergeState(R, (), ()), "reference", P, EX)
    assert pl.path == ("gap.accept",) and failing(EX, P, pl) == []
    tr, a = pl.vehicles[0].traj, P.types[vtype].accel
    v_soon = tr.at(EX, EX.num(F(1, 10)))[1]
    if v < P.v_ramp:
        assert v_soon.lo == v_soon.hi == v + a / 10
    else:
        assert v_soon.lo == v_soon.hi == v  # at v_ramp already: its nominal run
    # Never faster than v_ramp while on the ramp upstream of the lane (x < 0).
    for t in (EX.num(F(k, 2)) for k in range(200)):
        x_t, v_t = tr.at(EX, t)
        if EX.lt(x_t, EX.num(0)):
            assert EX.le(v_t, EX.num(P.v_ramp))
    # Fast enough, at most the nominal time to the lane at v_ramp plus the time to reach it.
    bound = -x / P.v_ramp + P.v_ramp / a + P.types[vtype].length / P.v_min
    assert EX.le(pl.merge_time, EX.num(bound))


def test_fallback_too_close_brakes_at_maximum() -> None:
    # 5 m before the stop point at 16 m/s: even the CAT's 4 m/s² cannot stop there
    pl = fallback(EX, P, Vehicle("R", "CAT", "ramp", F(185), F(16)))
    x_rest, decel = rest_point(pl)
    assert decel == P.types["CAT"].decel
    assert x_rest == 185 + F(256, 8)


def test_fallback_of_the_corpus_file() -> None:
    scn = load(CORPUS / "fallback.json")
    pl = plan(state(scn, exact=True), "reference", scn.world(), EX)
    assert pl.path == ("fallback",)
    x_rest, decel = rest_point(pl)
    assert x_rest == wait_at(P, scn.vehicle("R").type) and decel <= P.types[scn.vehicle("R").type].decel


# --------------------------------------------------------------------------------------
# §3.2.1 candidates and the neighbourhood


def test_candidates_ordered_by_time_difference() -> None:
    R = Vehicle("R", "CAT", "ramp", F(-32), F(16))  # t_normal = 2 s
    a = Vehicle("a", "CAV", "outer", F(-56), F(22))  # t_r = 6, x_m = 76, t_m = 6: |Δt| = 0
    b = Vehicle("b", "CAV", "outer", F(-100), F(22))  # t_m = 8: |Δt| = 2
    c = Vehicle("c", "CAV", "outer", F(-3), F(19))  # t_r = 4, x_m = 35, t_m = 2: |Δt| = 2, ahead of b
    d = Vehicle("d", "CAV", "outer", F(0), F(25))  # t_r = 8, x_m = 123, t_m = 4.92: |Δt| = 3.08
    st = MergeState(R, (d, b, c, a), ())
    for ar in (FLOAT, EX):
        assert [v.id for v in candidates(ar, P, st)] == ["a", "c", "b", "d"]
    _, t_r, x_m = ramp_arrival(EX, P, R, EX.num(22))
    assert (t_r.lo, x_m.lo) == (6, 76)
    _, t_r, x_m = ramp_arrival(EX, P, R, EX.num(19))
    assert (t_r.lo, x_m.lo) == (4, 35)


def test_neighbourhood_picks_nearest() -> None:
    R = Vehicle("R", "CAT", "ramp", F(-100), F(15))
    p = Vehicle("p", "CAV", "outer", F(0), F(20))
    outer = tuple(Vehicle(i, "CAV", "outer", F(x), F(20)) for i, x in
                  [("o30", 30), ("o10", 10), ("o-20", -20), ("o-8", -8)])
    inner = tuple(Vehicle(i, "CAV", "inner", F(x), F(22)) for i, x in
                  [("i15", 15), ("i0", 0), ("i-1", -1), ("i-30", -30)])
    nb = neighbourhood(MergeState(R, (*outer, p), inner), p)
    assert (nb.pm1.id, nb.pp1.id, nb.q.id, nb.qp1.id) == ("o10", "o-8", "i0", "i-1")
    nb = neighbourhood(MergeState(R, (p,), ()), p)
    assert (nb.pm1, nb.pp1, nb.q, nb.qp1) == (None, None, None, None)


def test_reference_tries_later_candidates_paper_does_not() -> None:
    # the fallback corpus state: reference finds no feasible p, paper commits to the first
    scn = load(CORPUS / "fallback.json")
    st = state(scn)
    first = candidates(FLOAT, P, st)[0]
    assert plan(st, "paper", P, FLOAT).coop == first.id
    assert plan(st, "reference", P, FLOAT).coop is None
