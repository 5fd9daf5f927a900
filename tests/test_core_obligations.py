"""The obligations, the plan check and the domain say no to hand-built wrong inputs.

Mixed CAV/CAT plans over exact rationals that break one obligation each are caught by
``verify.core.obligations.checks`` evaluated exactly, while a twin that keeps it passes
every check.  The gap plans put a CAT leader (7 m) just ahead of a CAV follower (5 m):
the gap passes only if the follower's length were used.  The plan check rejects a
plan whose pair interval is non-empty and violated; the documented edges of the
domain are inside it.

Each test takes no fixture: ``tests/test_core_mutants.py`` calls them with verifier
mutants applied and expects one of them to fail.
"""

from __future__ import annotations

from fractions import Fraction as F

import z3
from mergeproof.strategies.arith import ExactArith
from mergeproof.strategies.domain import Domain, conditions
from mergeproof.strategies.kinematics import Trajectory, min_gap
from mergeproof.strategies.params import DEFAULT
from mergeproof.strategies.plan import Plan, VehiclePlan
from mergeproof.strategies.safety import conditions as plan_check
from mergeproof.strategies.state import Neighbourhood, Vehicle
from mergeproof.verify.core.domain import shapes, symbolic_state
from mergeproof.verify.core.obligations import checks, everyone
from mergeproof.verify.core.recheck import neighbourhood, room_instants

AR = ExactArith()
P = DEFAULT
MERGE_SPEED = "v_merge in [v_min, v_max] (Eq 15)"


def n(x: int | float | F | str) -> object:
    return AR.num(F(x))


def traj(x0: object, v0: object, *segs: tuple[object, object]) -> Trajectory:
    """From (x0, v0) at t = 0 under accelerations ``(start, a)``; none: constant speed."""
    return Trajectory(n(x0), n(v0), tuple((n(t), n(a)) for t, a in segs) or ((n(0), n(0)),))


def veh(vid: str, vtype: str, lane: str, x: object, v: object) -> Vehicle:
    return Vehicle(vid, vtype, lane, n(x), n(v))


def plan_of(*vps: VehiclePlan, order: dict | None = None) -> Plan:
    return Plan("reference", ("hand-built",), True, vps, order=order or {})


def resting_R(vtype: str = "CAV") -> VehiclePlan:
    """R planned to wait on the ramp at rest (so ``lane.end`` holds)."""
    return VehiclePlan("R", vtype, "ramp", traj(-100, 0))


def nb_of(R: Vehicle, p: Vehicle, pm1: Vehicle | None = None, qp1: Vehicle | None = None) -> Neighbourhood:
    return Neighbourhood(R, p, pm1, None, None, qp1)


def broken(plan: Plan, nb: Neighbourhood, traffic: str = "constant") -> set[tuple[str, str]]:
    """(obligation, detail) of every check of one traffic model (untimed ones count as
    ``constant``) the plan breaks, exactly; a timed check at its interval's start and at
    the closed-form worst instants of either order (of the gap, or of Room_ρ)."""
    vs = {v.id: v for v in everyone(AR, plan, nb)[0]}
    out = set()
    for c in checks(AR, P, plan, nb, n(30)):
        if c.traffic != traffic:
            continue
        if c.interval is None:
            ts = [None]
        else:
            lo, hi = c.interval
            a, b = (vs[i] for i in c.pair)
            L = {v.id: n(P.types[v.vtype].length) for v in (a, b)}
            if traffic == "braking":
                ts = [lo] + [t for x, y in ((a, b), (b, a))
                             for t in room_instants(AR, P, x, y, L[x.id], lo, hi)]
            else:
                ts = [lo] + [min_gap(AR, x.traj, y.traj, L[x.id], lo, hi)[1] for x, y in ((a, b), (b, a))]
        if not all(c.holds(AR, t) for t in ts):
            out.add((c.obligation, c.detail))
    return out


def gap_merge_case(ahead: str) -> tuple[Plan, Neighbourhood]:
    """R (CAV) merges at t = 1 at x = 0 behind p (CAT, unplanned), ``ahead`` m in front."""
    R = VehiclePlan("R", "CAV", "ramp", traj(-20, 20), n(1), "outer")
    x_p = F(ahead) - 20  # p drives 20 m by t = 1
    return plan_of(R), nb_of(veh("R", "CAV", "ramp", -20, 20), veh("p", "CAT", "outer", x_p, 20))


def test_checks_catch_gap_merge() -> None:
    assert broken(*gap_merge_case("9.24")) == set()  # 9.24 - 7 = 2.24 >= S_safe
    # 7.24 m: 0.24 behind a 7 m truck (2.24 if it were 5 m long)
    assert broken(*gap_merge_case("7.24")) == {("gap.merge", "R~p"), ("gap.continuous", "outer:R~p")}


def test_braking_checks_catch_a_merge_without_room() -> None:
    """2.24 m behind a truck at 20 m/s keeps S_safe, not Room_ρ of a CAV (S_safe + about
    4.4 m): the braking model's gap.merge and gap.continuous say no; 13 m of gap passes."""
    assert broken(*gap_merge_case("9.24"), "braking") == {("gap.merge", "outer:R~p"),
                                                          ("gap.continuous", "outer:R~p")}
    assert broken(*gap_merge_case("20"), "braking") == set()


def gap_lane_change_case(behind: str) -> tuple[Plan, Neighbourhood]:
    """p (CAT) changes to the inner lane at t = 1 in front of q+1 (CAV, unplanned)."""
    p = VehiclePlan("p", "CAT", "outer", traj(0, 20), n(1), "inner")
    nb = nb_of(veh("R", "CAV", "ramp", -100, 0), veh("p", "CAT", "outer", 0, 20),
               qp1=veh("qp1", "CAV", "inner", -F(behind), 20))
    return plan_of(resting_R(), p), nb


def test_checks_catch_gap_lane_change() -> None:
    assert broken(*gap_lane_change_case("9.24")) == set()
    bad = broken(*gap_lane_change_case("7.24"))
    assert bad == {("gap.lane_change", "p~qp1"), ("gap.continuous", "inner:p~qp1")}


def gap_continuous_case(x_p: str) -> tuple[Plan, Neighbourhood]:
    """p (CAV) speeds up to 24 m/s and back behind p-1 (CAT, unplanned, 20 m/s): it
    gains 8 m by t = 4, its closest instant."""
    p = VehiclePlan("p", "CAV", "outer", traj(x_p, 20, (0, 2), (2, -2), (4, 0)))
    nb = nb_of(veh("R", "CAV", "ramp", -100, 0), veh("p", "CAV", "outer", x_p, 20),
               pm1=veh("pm1", "CAT", "outer", 50, 20))
    return plan_of(resting_R(), p), nb


def test_checks_catch_gap_continuous() -> None:
    assert broken(*gap_continuous_case("32.76")) == set()
    plan, nb = gap_continuous_case("34.76")  # 8.24 m at t = 0, 0.24 m at t = 4
    assert broken(plan, nb) == {("gap.continuous", "outer:p~pm1")}
    (chk,) = [c for c in checks(AR, P, plan, nb, n(30))
              if c.detail == "outer:p~pm1" and c.traffic == "constant"]
    assert chk.holds(AR, n(0)) and not chk.holds(AR, n(4))  # only continuous time sees it


def test_checks_catch_actuation_speed_lane_end() -> None:
    far_p = veh("p", "CAV", "outer", -500, 20)

    def R_only(R: VehiclePlan, x: object = -100, v: object = 0) -> set[tuple[str, str]]:
        return broken(plan_of(R), nb_of(veh("R", R.vtype, "ramp", x, v), far_p))

    # a CAT brakes at most 4 m/s^2 (a CAV 4.5): the type is what matters
    def braking(vtype: str, a: str, t_rest: F) -> VehiclePlan:
        return VehiclePlan("R", vtype, "ramp", traj(-100, 10, (0, a), (t_rest, 0)))

    assert R_only(braking("CAT", "-4", F(5, 2)), v=10) == set()
    assert R_only(braking("CAV", "-4.25", F(40, 17)), v=10) == set()
    assert R_only(braking("CAT", "-4.25", F(40, 17)), v=10) == {("actuation", "R")}
    # R merges at x = 199 / 201 (L_b = 200), and at 17 / 16 m/s (v_min = 16.67)
    assert R_only(VehiclePlan("R", "CAV", "ramp", traj(179, 20), n(1), "outer"), 179, 20) == set()
    assert R_only(VehiclePlan("R", "CAV", "ramp", traj(181, 20), n(1), "outer"), 181, 20
                  ) == {("lane.end", "0 <= x_merge <= L_b")}
    assert R_only(VehiclePlan("R", "CAV", "ramp", traj(-17, 17), n(1), "outer"), -17, 17) == set()
    assert R_only(VehiclePlan("R", "CAV", "ramp", traj(-16, 16), n(1), "outer"), -16, 16
                  ) == {("speed", MERGE_SPEED)}
    assert R_only(VehiclePlan("R", "CAV", "ramp", traj(201, 0)), 201) == {("lane.end", "R rests before L_b")}
    # p's planned speed: 27.5 / 28 m/s (v_max = 27.78), and below 0
    for segs, bad in ((((0, F(1, 2)), (1, 0)), False), (((0, 1), (1, 0)), True)):
        p = VehiclePlan("p", "CAV", "outer", traj(-500, 27, *segs))
        got = broken(plan_of(resting_R(), p), nb_of(veh("R", "CAV", "ramp", -100, 0), far_p))
        assert got == ({("speed", "p")} if bad else set())
    p = VehiclePlan("p", "CAV", "outer", traj(-500, 5, (0, -2), (5, 0)))
    assert ("speed", "p") in broken(plan_of(resting_R(), p), nb_of(veh("R", "CAV", "ramp", -100, 0), far_p))


# --------------------------------------------------------------------------------------
# reference's plan check


def verdicts(*vps: VehiclePlan, order: dict) -> dict[str, bool]:
    return dict(plan_check(AR, P, plan_of(*vps, order=order)))


def test_plan_check_rejects_a_violated_pair() -> None:
    """p+1 (CAV) closes in on p (CAT) from 3 m while both are in the outer lane, on
    [0, 10.1): p+1 changes lanes at t = 10 (plus the replay's step)."""
    p = VehiclePlan("p", "CAT", "outer", traj(50, 20))
    order = {"outer": ("p", "pp1"), "inner": ("pp1",)}
    closing = VehiclePlan("pp1", "CAV", "outer", traj(40, 20, (0, 1), (4, 0)), n(10), "inner")
    keeping = VehiclePlan("pp1", "CAV", "outer", traj(35, 20), n(10), "inner")
    tight = VehiclePlan("pp1", "CAV", "outer", traj(40, 20), n(10), "inner")
    got = verdicts(p, closing, order=order)
    assert got["gap:outer:pp1->p"] is False and got["room:outer:pp1->p"] is False
    assert all(ok for name, ok in got.items() if not name.endswith(":outer:pp1->p"))
    assert all(verdicts(p, keeping, order=order).values())
    # 3 m at equal speeds keeps S_safe, not the braking model's room (about 4.4 m at 20 m/s)
    got = verdicts(p, tight, order=order)
    assert got["gap:outer:pp1->p"] is True and got["room:outer:pp1->p"] is False
    # The same with p+1 staying in the lane: the interval [0, inf) has no end.
    stays = VehiclePlan("pp1", "CAV", "outer", traj(40, 20, (0, F(1, 10)), (4, 0)))
    assert verdicts(p, stays, order={"outer": ("p", "pp1")})["gap:outer:pp1->p"] is False
    # Never in the lane together (p leaves at 1 + step, R enters at 5): no gap to keep.
    leaves = VehiclePlan("p", "CAT", "outer", traj(50, 20), n(1), "inner")
    enters = VehiclePlan("R", "CAV", "ramp", traj(45, 20), n(5), "outer")
    assert all(verdicts(leaves, enters, order={"outer": ("p", "R")}).values())


# --------------------------------------------------------------------------------------
# the domain


#: The documented ranges (``strategies.domain.Domain``, printed in every proof report):
#: R on the whole ramp, its body from the ramp's start (-400 m) on, to L_b, at 0 to v_max;
#: mainline vehicles on the whole mainline (bodies in -1000 m to 700 m, SPEC §1) at 0 to v_max.  A
#: domain may grow; these edges must stay inside (R at 100 m, not L_b: at v_max it could
#: not stop before L_b).
EDGES = {"R.x": (P.ramp_start + P.types["CAV"].length, F(100)), "R.v": (F(0), P.v_max),
         "p.x": (P.main_start + P.types["CAV"].length, P.main_end), "p.v": (F(0), P.v_max)}


def corners() -> list[dict[str, F]]:
    out: list[dict[str, F]] = [{}]
    for name, ends in EDGES.items():
        out = [dict(c, **{name: e}) for c in out for e in ends]
    return out


def test_domain_edges_are_inside() -> None:
    shape, dom = shapes()[0], Domain()
    _, cs = symbolic_state(shape, dom, P)
    for c in corners():
        assert all(conditions(AR, neighbourhood(shape, c, AR), dom, P)), c
        s = z3.Solver()  # the proofs' own constraints admit it too
        s.add(*cs, *[z3.Real(k) == z3.RealVal(str(v)) for k, v in c.items()])
        assert s.check() == z3.sat, c
    # R at rest at the very end of the acceleration lane is inside too
    end = dict(corners()[0], **{"R.x": P.L_b, "R.v": F(0)})
    assert all(conditions(AR, neighbourhood(shape, end, AR), dom, P))
    # and R's body upstream of the ramp's start (-400 m), or a vehicle at a speed outside [0, v_max], is
    # not: the test can fail
    for k, bad in (("R.x", P.ramp_start + 5 - F(1, 100)), ("R.v", P.v_max + F(1, 100)), ("p.v", F(-1, 100))):
        assert not all(conditions(AR, neighbourhood(shape, dict(corners()[0], **{k: bad}), AR), dom, P)), k
    # R on the acceleration lane is inside only while it can still stop before L_b
    late = dict(corners()[0], **{"R.x": F(199), "R.v": F(16)})
    assert not all(conditions(AR, neighbourhood(shape, late, AR), dom, P))
