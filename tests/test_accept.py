"""``gap.accept``'s merge speed (``strategies.accept``, DEVIATIONS Ref-19): where v* is out of
the lane end's reach, the ``match`` try merges on reaching ``top_speed`` instead of failing
the lane end, and a truck reaching the lane at v_ramp takes gaps it could not at v_min."""

from __future__ import annotations

from fractions import Fraction as F

from mergeproof.strategies.accept import top_speed, wait_at
from mergeproof.strategies.arith import FLOAT, ExactArith
from mergeproof.strategies.cases import Ctx
from mergeproof.strategies.controllers import decide
from mergeproof.strategies.params import DEFAULT as P
from mergeproof.strategies.state import Vehicle, gap

EX = ExactArith()


def stop_point(x: float, v: float, vtype: str) -> float:
    """Where R at x, v stops after a refused entry: one step at v, then its type's decel."""
    return x + v * float(P.step) + v * v / (2 * float(P.types[vtype].decel))


def test_top_speed_leaves_exactly_the_room_to_stop_before_the_lane_end() -> None:
    for vtype in ("CAV", "CAT"):
        x0 = float(wait_at(P, vtype))
        v = top_speed(Ctx(FLOAT, P, "reference", True), Vehicle("R", vtype, "ramp", x0, 0.0), x0)
        x_m = x0 + v * v / (2 * float(P.types[vtype].accel))
        assert abs(stop_point(x_m, v, vtype) - float(P.L_b - P.plan_margin)) < 1e-9
        assert v > float(P.v_min) + 3  # far above Eq (15)'s floor: the point of resting there


def test_a_truck_at_v_ramp_merges_fast_where_v_min_is_refused() -> None:
    R = Vehicle("R", "CAT", "ramp", F(-50), P.v_ramp)
    lead_speed = F(53, 2)
    taken = []
    for back in range(0, 400, 10):
        f = Vehicle("f", "CAV", "outer", F(-50 - back), lead_speed)
        fast = decide(EX, P, gap(R, None, f, match=True), "reference")
        slow = decide(EX, P, gap(R, None, f, match=False), "reference")
        if fast is None:
            continue
        vm = fast.v_merge
        assert EX.lt(EX.num(P.v_min), vm) and EX.lt(vm, EX.num(P.v_max))  # capped, above v_min
        assert float(fast.merge_x.hi) >= float(P.types["CAT"].length)
        assert stop_point(float(fast.merge_x.hi), float(vm.hi), "CAT") <= float(P.L_b)
        # Independently of the checks: f, at its speed, stays S_safe behind R's tail from the
        # merge on (R's speed only grows after it, f's is constant).
        traj = fast.vehicle("R").traj
        t_m = fast.merge_time.hi
        for k in range(0, 400):
            t = t_m + F(k, 10)
            tail = traj.position(EX, EX.num(t)).lo - P.types["CAT"].length
            assert tail - (f.x + f.v * t) >= P.S_safe
        taken.append((back, slow is None))
    assert taken, "no follower position lets the truck merge"
    # Some follower positions only the capped match allows: at v_min f would need far more room.
    assert any(refused for _, refused in taken)
