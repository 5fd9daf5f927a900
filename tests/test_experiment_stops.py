"""``scenarios.experiment.stops``: which gaps a ramp vehicle at rest could take."""

from __future__ import annotations

from mergeproof.scenarios.experiment.stops import Stops, observe, summary, takeable
from mergeproof.strategies.arith import FLOAT
from mergeproof.strategies.params import DEFAULT
from mergeproof.strategies.shield import room_distance

P = DEFAULT
TYPES = {"R": "CAV", "l": "CAV", "f": "CAV", "T": "CAT"}
X = 150.0  # R at rest here, on the acceleration lane


def constant_need(v_f: float, rtype: str = "CAV") -> float:
    """The follower gap the constant model needs: S_safe + v_f²/(2 A_R) (Eq (14))."""
    return float(P.S_safe) + v_f * v_f / (2.0 * float(P.types[rtype].accel))


def behind(g: float, v: float, vid: str = "f") -> tuple[float, float, str]:
    """An outer-lane vehicle whose front is ``g`` behind R's rear."""
    return (X - float(P.types["CAV"].length) - g, v, vid)


def test_an_empty_outer_lane_is_a_gap() -> None:
    assert takeable(P, TYPES, "R", X, [])


def test_a_fast_follower_needs_the_constant_models_distance() -> None:
    # A follower at 10 m/s: the constant model (R speeding up from rest) needs more than
    # Room_ρ here, so the boundary is S_safe + v_f²/(2 A_R).
    need = constant_need(10.0)
    assert takeable(P, TYPES, "R", X, [behind(need + 0.01, 10.0)])
    assert not takeable(P, TYPES, "R", X, [behind(need - 0.01, 10.0)])
    # At 27 m/s, 100 m back is no gap; 200 m is.
    assert not takeable(P, TYPES, "R", X, [behind(100.0, 27.0)])
    assert takeable(P, TYPES, "R", X, [behind(200.0, 27.0)])


def test_a_stopped_follower_needs_room_for_its_reaction_step() -> None:
    # Room_ρ: the follower may speed up at A_f for a step before it brakes.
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
