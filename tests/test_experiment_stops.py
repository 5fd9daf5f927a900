"""``scenarios.experiment.stops``: which gaps a ramp vehicle at rest could take."""

from __future__ import annotations

import pytest
from mergeproof.scenarios.experiment.stops import Stops, observe, summary, takeable
from mergeproof.strategies.arith import FLOAT
from mergeproof.strategies.params import DEFAULT
from mergeproof.strategies.shield import room_distance

P = DEFAULT
TYPES = {"R": "CAV", "l": "CAV", "f": "CAV", "T": "CAT"}
X = 150.0  # R at rest here, on the acceleration lane


def room_margin_min(x_R: float, lead: tuple[float, float] | None, follow: tuple[float, float] | None,
                    horizon: float = 60.0, dt: float = 0.01) -> float:
    """The smallest Room_ρ margin along R's run from rest (A_R to its leader's speed or
    v_max), sampled every ``dt``: g − S_safe − max(0, D_ρ), by ``room_distance`` at
    each instant — independent of the closed form ``takeable`` uses."""
    a, L = float(P.types["CAV"].accel), float(P.types["CAV"].length)
    v_star = float(P.v_max) if lead is None else min(float(P.v_max), lead[1])
    worst, t = float("inf"), 0.0
    while t <= horizon:
        v_R = min(a * t, v_star)
        t1 = v_star / a
        x = x_R + (a * t * t / 2 if t <= t1 else a * t1 * t1 / 2 + v_star * (t - t1))
        for pair in ((lead, "lead"), (follow, "follow")):
            veh, role = pair
            if veh is None:
                continue
            xo, vo = veh[0] + veh[1] * t, veh[1]
            if role == "lead":
                g, d = xo - L - x, room_distance(FLOAT, P, "CAV", "CAV", v_R, vo)
            else:
                g, d = x - L - xo, room_distance(FLOAT, P, "CAV", "CAV", vo, v_R)
            worst = min(worst, g - float(P.S_safe) - max(0.0, d))
        t += dt
    return worst


def behind(g: float, v: float, vid: str = "f") -> tuple[float, float, str]:
    """An outer-lane vehicle whose front is ``g`` behind R's rear."""
    return (X - float(P.types["CAV"].length) - g, v, vid)


def test_an_empty_outer_lane_is_a_gap() -> None:
    assert takeable(P, TYPES, "R", X, [])


def test_a_fast_follower_needs_room_along_the_whole_run() -> None:
    assert not takeable(P, TYPES, "R", X, [behind(100.0, 27.0)])
    assert takeable(P, TYPES, "R", X, [behind(300.0, 27.0)])


@pytest.mark.parametrize("g,v", [(20.0, 5.0), (25.0, 12.0), (90.0, 12.0), (60.0, 20.0), (120.0, 20.0),
                                 (100.0, 25.0), (180.0, 25.0), (150.0, 27.0), (230.0, 27.0), (8.0, 0.0)])
def test_takeable_agrees_with_room_sampled_along_the_run(g: float, v: float) -> None:
    f = behind(g, v)
    margin = room_margin_min(X, None, (f[0], f[1]))
    assert abs(margin) > 0.05  # away from the boundary, where sampling decides alike
    assert takeable(P, TYPES, "R", X, [f]) == (margin >= 0.0)


def test_a_stopped_follower_needs_room_for_its_reaction_step() -> None:
    # Room_ρ: the follower may speed up at A_f for a step before it brakes; R only pulls away.
    need = float(P.S_safe) + room_distance(FLOAT, P, "CAV", "CAV", 0.0, 0.0)
    assert 0.0 < need - float(P.S_safe) < 0.1
    assert takeable(P, TYPES, "R", X, [behind(need + 0.001, 0.0)])
    assert not takeable(P, TYPES, "R", X, [behind(need - 0.001, 0.0)])


def test_the_leader_must_be_clear_ahead() -> None:
    L = float(P.types["CAV"].length)
    fast_clear = (X + L + 2.0, 25.0, "l")  # rear 2 m ahead of R's front, pulling away
    alongside = (X + 1.0, 25.0, "l")  # its rear is behind R's front
    assert takeable(P, TYPES, "R", X, [fast_clear])
    assert not takeable(P, TYPES, "R", X, [alongside])
    # A leader at rest 1 m ahead: R could not even start (Room_ρ: R speeds up for a step).
    assert not takeable(P, TYPES, "R", X, [(X + L + 1.0, 0.0, "l")])


def test_observe_and_summary_count_steps_and_vehicles() -> None:
    st = Stops()
    for _ in range(3):
        observe(st, P, TYPES, [("R", X), ("T", 60.0)], [behind(100.0, 27.0)])  # no gap for R
    observe(st, P, TYPES, [("R", X)], [])  # then the lane is empty
    s = summary(st, float(P.step))
    # T (a CAT at 60 m) has the follower 3 m behind its rear: never a gap.
    assert s == {"vehicles": 2, "seconds": 0.7, "with_gap_vehicles": 1, "with_gap_seconds": 0.1}
