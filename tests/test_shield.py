"""The `braking` model's runtime shield (strategies/shield.py) and its z3 proof (verify/core/shield.py).

The proof must give `proved` everywhere; deliberately weakened shields (``Rule``: no
reaction term, b_f in place of min(b_f, b_l)) must be refuted with counterexamples that
this file re-checks once more by its own exact simulation of the step; the float shield
must agree with the exact one; a braking-leader scenario run over exact rationals keeps
S_safe under the shield and breaks it without; BRAKING-MODEL.md's worked numbers.
"""

from __future__ import annotations

import random
from fractions import Fraction as F

import pytest
from mergeproof.strategies import shield as sh
from mergeproof.strategies.arith import FLOAT, ExactArith, Interval
from mergeproof.strategies.kinematics import Piece, Trajectory, min_gap
from mergeproof.strategies.params import DEFAULT as P
from mergeproof.strategies.shield import NO_REACTION, OWN_DECEL, SOUND, Rule
from mergeproof.verify.core.shield import PAIRS, PARTS, prove_shield

EX = ExactArith()
n = EX.num
S = P.S_safe


def pt(v: Interval) -> F:
    assert isinstance(v, Interval) and v.point, v
    return v.lo


# --------------------------------------------------------------------------------------
# the proof


@pytest.fixture(scope="module")
def sound() -> list[dict]:
    return prove_shield(P)


def test_every_part_and_pair_is_proved(sound: list[dict]) -> None:
    assert len(sound) == len(PARTS) * len(PAIRS)
    assert {(e["part"], e["follower"], e["leader"]) for e in sound} == {
        (p, f, lt) for p in PARTS for f, lt in PAIRS}
    bad = [(e["detail"], e["status"], e["note"]) for e in sound if e["status"] != "proved"]
    assert not bad
    assert all(e["id"] == "shield" and e["traffic"] == "braking" and e["values"] is None for e in sound)
    assert sum(e["seconds"] for e in sound) < 60  # ~2 s here; a regression to the direct queries is minutes


def test_handback_states_necessity_only_where_it_holds(sound: list[dict]) -> None:
    for e in sound:
        if e["part"] == "handback":
            tight = P.types[e["follower"]].decel <= P.types[e["leader"]].decel
            assert ("handback.tight" in e["claims"]) == tight


def simulate_step(f_type: str, l_type: str, g: F, vf: F, vl: F, a: F, t: F) -> tuple[F, F, F]:
    """This file's own exact motion (independent of step_state): f at a from 0, speed
    clamped in [0, v_max]; l braking at b_l from g (its rear bumper) to rest.
    Returns (gap, v_f, v_l) at t."""
    def move(v: F, acc: F, t: F) -> tuple[F, F]:
        bound = F(0) if acc < 0 else P.v_max
        hit = t if acc == 0 else min(t, (bound - v) / acc)
        v_hit = v + acc * hit
        return v * hit + acc * hit * hit / 2 + v_hit * (t - hit), v_hit
    xf, vf_t = move(vf, a, t)
    xl, vl_t = move(vl, -P.types[l_type].decel, t)
    return g + xl - xf, vf_t, vl_t


def confirm(e: dict, rule: Rule) -> None:
    """A counterexample of a step part: the start state is in the rule's Inv, the rule's
    shield answers the claimed command, and the step then breaks the claimed conclusion."""
    v = {k: F(x) for k, x in e["values"].items()}
    ft, lt = e["follower"], e["leader"]
    assert sh.inv(EX, P, ft, lt, n(v["g"]), n(v["v_f"]), n(v["v_l"]), rule)
    if e["part"].startswith("step.monitor"):
        a, why = sh.command(EX, P, ft, lt, n(v["g"]), n(v["v_f"]), n(v["v_l"]), n(v["a_p"]), rule)
        assert why is None
        a = pt(a)
    else:
        a = -P.types[ft].decel
    hits = []
    for t in (v["t"], P.step):
        gap, vf_t, vl_t = simulate_step(ft, lt, v["g"], v["v_f"], v["v_l"], a, t)
        ok = gap >= S if e["part"].endswith("gap") else sh.inv(EX, P, ft, lt, n(gap), n(vf_t), n(vl_t), rule)
        hits.append(not ok)
    assert any(hits), e


def test_no_reaction_term_is_refuted() -> None:
    res = prove_shield(P, NO_REACTION, parts=("step.monitor.gap", "step.monitor.inv"))
    assert {e["status"] for e in res} == {"counterexample"}
    for e in res:
        confirm(e, NO_REACTION)
        # The sound shield refuses the command the weakened one let through.
        v = {k: F(x) for k, x in e["values"].items()}
        args = (n(v["g"]), n(v["v_f"]), n(v["v_l"]), n(v["a_p"]))
        assert sh.command(EX, P, e["follower"], e["leader"], *args)[1] is not None


def test_own_deceleration_is_refuted_where_the_follower_brakes_harder() -> None:
    res = prove_shield(P, OWN_DECEL, parts=("step.brake.gap",))
    by = {(e["follower"], e["leader"]): e for e in res}
    # b_f ≤ b_l: min(b_f, b_l) = b_f, the rule is the sound one.
    assert all(by[p]["status"] == "proved" for p in PAIRS if p != ("CAV", "CAT"))
    e = by[("CAV", "CAT")]  # the RSS pitfall: the gap dips inside the braking manoeuvre
    assert e["status"] == "counterexample"
    confirm(e, OWN_DECEL)
    v = {k: F(x) for k, x in e["values"].items()}
    assert not sh.inv(EX, P, "CAV", "CAT", n(v["g"]), n(v["v_f"]), n(v["v_l"]))


def test_rule_rejects_unknown_capability() -> None:
    with pytest.raises(ValueError):
        Rule(capability="max")


# --------------------------------------------------------------------------------------
# the formulas


def test_worked_numbers_of_the_braking_model_notes() -> None:
    # CAT behind a CAV, both at 25 m/s: 625/8 − 625/9 ≈ 8.7 m, plus 2.5 m of reaction.
    assert pt(sh.excess(EX, P, "CAT", "CAV", n(25), n(25))) == F(625, 8) - F(625, 9)
    d = pt(sh.room_distance(EX, P, "CAT", "CAV", n(25), n(25), n(0)))
    assert d == F(805, 72) and round(float(d), 1) == 11.2
    # CAV behind a CAT: b' = min(4.5, 4) = 4, the braking terms cancel, the reaction remains.
    assert pt(sh.room_distance(EX, P, "CAV", "CAT", n(25), n(25), n(0))) == F(5, 2)
    # With the bound A_f (the default): a⁺ρ²/2 + the speed gained in the step, CAT A_f = 1.5.
    full = pt(sh.room_distance(EX, P, "CAT", "CAV", n(25), n(25)))
    assert full == F(5, 2) + F(3, 400) + (25 + F(3, 20)) ** 2 / 8 - F(625, 9)
    # The shield's monitor: at S + D_ρ exactly the planned 0 passes, a millimetre less it brakes.
    at = S + d
    assert sh.command(EX, P, "CAT", "CAV", n(at), n(25), n(25), n(0)) == (n(0), None)
    assert sh.command(EX, P, "CAT", "CAV", n(at - F(1, 1000)), n(25), n(25), n(0)) == (n(-4), "monitor")


def test_braking_harder_than_b_prime_needs_only_inv() -> None:
    # CAV behind CAV at the Inv boundary: any a ≤ −b' passes, a milder deceleration does not.
    g = S + pt(sh.excess(EX, P, "CAV", "CAV", n(20), n(10)))
    assert sh.safe_step(EX, P, "CAV", "CAV", n(g), n(20), n(10), n(F(-9, 2)))
    assert not sh.safe_step(EX, P, "CAV", "CAV", n(g), n(20), n(10), n(-4))
    assert sh.command(EX, P, "CAV", "CAV", n(g - 1), n(20), n(10), n(0))[1] == "outside_invariant"


def test_step_state_is_the_clamped_motion() -> None:
    for v, a, t in [(F(1, 5), F(-9, 2), F(1, 10)), (F(27), F(5, 2), F(1, 2)), (F(10), F(-1), F(1, 10)),
                    (F(0), F(-4), F(1, 10)), (P.v_max, F(3, 2), F(1, 10))]:
        x, vt = sh.step_state(EX, P, n(0), n(v), n(a), n(t))
        tr = Trajectory(n(0), n(v), ((n(0), n(a)),)).clamped(EX, n(P.v_max))
        assert (pt(x), pt(vt)) == (pt(tr.position(EX, n(t))), pt(tr.speed(EX, n(t))))


def test_float_command_agrees_with_exact_on_random_states() -> None:
    rng = random.Random(7)
    kinds: set[str | None] = set()
    for _ in range(3000):
        ft, lt = rng.choice(PAIRS)
        vf, vl = rng.uniform(0, float(P.v_max)), rng.uniform(0, float(P.v_max))
        base = float(S) + max(0.0, float(sh.excess(FLOAT, P, ft, lt, vf, vl)))
        g = base + rng.choice([rng.uniform(-1, 4), rng.uniform(0, 0.5), rng.uniform(-0.05, 0.05)])
        a = rng.uniform(-5, 3)
        fa, fwhy = sh.command(FLOAT, P, ft, lt, g, vf, vl, a)
        ea, ewhy = sh.command(EX, P, ft, lt, n(F(g)), n(F(vf)), n(F(vl)), n(F(a)))
        assert (fwhy, fa) == (ewhy, float(pt(ea))), (ft, lt, g, vf, vl, a)
        kinds.add(fwhy)
    assert kinds == {None, "monitor", "outside_invariant"}


def test_room_ge_keeps_the_shield_silent_under_nominal_traffic() -> None:
    # CAT follower behind a CAV, both at 25 m/s, then the follower accelerates gently.
    L = P.types["CAV"].length
    for extra, want in ((F(0), True), (F(-1, 100), False)):
        g0 = S + pt(sh.room_distance(EX, P, "CAT", "CAV", n(25), n(25))) + extra
        lead = Piece(n(0), None, n(g0 + L), n(25), n(0))
        follow = Piece(n(0), None, n(0), n(25), n(0))
        assert sh.room_ge(EX, P, lead, follow, n(L), n(0), n(10), "CAT", "CAV") is want
        assert sh.room_ge(EX, P, lead, follow, n(L), n(0), None, "CAT", "CAV") is want
    # Converging: the follower at 25 behind a leader at 24 — fine for 2 s, not for 20 s.
    g0 = S + pt(sh.room_distance(EX, P, "CAT", "CAV", n(25), n(24))) + 3
    lead = Piece(n(0), None, n(g0 + L), n(24), n(0))
    follow = Piece(n(0), None, n(0), n(25), n(0))
    assert sh.room_ge(EX, P, lead, follow, n(L), n(0), n(2), "CAT", "CAV")
    assert not sh.room_ge(EX, P, lead, follow, n(L), n(0), n(20), "CAT", "CAV")
    # On the interval where it holds, every 0.1 s step's planned command up to A_f passes.
    for k in range(21):
        t = n(F(k, 10))
        g = lead.position(EX, t) - n(L) - follow.position(EX, t)
        for a in (F(0), F(3, 2), F(-1)):
            assert sh.command(EX, P, "CAT", "CAV", g, n(25), n(24), n(a))[1] is None


# --------------------------------------------------------------------------------------
# a scenario over exact rationals: a CAV leader brakes at 4.5 from 25 m/s


def braking_scenario(rule: Rule | None, g0: F, t_brake: F = F(95, 100), horizon: F = F(12)
                     ) -> tuple[F, int]:
    """CAT follower at 25 m/s planning to hold its speed, 0.1 s steps, behind a CAV that
    brakes at 4.5 to rest from ``t_brake`` (inside a step: f sees it one step late).
    ``rule`` None: the plan is followed blind.  (smallest gap over the run, shield
    interventions); the gap is minimised in closed form over the clamped motions."""
    L = P.types["CAV"].length
    lead = Trajectory(n(g0 + L), n(25), ((n(0), n(0)), (n(t_brake), n(F(-9, 2))))).clamped(EX, n(P.v_max))
    x, v, segs, fired = n(0), n(25), [], 0
    for k in range(int(horizon / P.step)):
        t = n(k * P.step)
        g, vl = lead.position(EX, t) - n(L) - x, lead.speed(EX, t)
        a, why = (n(0), None) if rule is None else sh.command(EX, P, "CAT", "CAV", g, v, vl, n(0), rule)
        fired += why is not None
        segs.append((t, a))
        x, v = sh.step_state(EX, P, x, v, a, n(P.step))
    follow = Trajectory(n(0), n(25), tuple(segs)).clamped(EX, n(P.v_max))
    assert pt(follow.position(EX, n(horizon))) == pt(x)  # the two motions agree
    return pt(min_gap(EX, lead, follow, n(L), n(0), n(horizon))[0]), fired


def test_braking_leader_scenario_shield_keeps_s_safe_blind_does_not() -> None:
    g0 = S + pt(sh.room_distance(EX, P, "CAT", "CAV", n(25), n(25), n(0)))  # S + 11.18 m
    assert sh.inv(EX, P, "CAT", "CAV", n(g0), n(25), n(25))
    shielded, fired = braking_scenario(SOUND, g0)
    assert S <= shielded < S + F(1, 10) and fired > 0  # tight: the room is not wasted
    blind, _ = braking_scenario(None, g0)
    assert blind < 0  # contact
    # Starting on the Inv boundary: the sound shield brakes at once and keeps S; the
    # shield without the reaction term reacts a step late and does not.
    g_inv = S + pt(sh.excess(EX, P, "CAT", "CAV", n(25), n(25)))
    assert braking_scenario(SOUND, g_inv)[0] >= S
    assert braking_scenario(NO_REACTION, g_inv)[0] < S


def test_leader_changing_lanes_away_needs_every_vehicle_ahead_monitored() -> None:
    """The immediate CAV leader (25 m/s) closes in on a stalled CAV and changes lanes away at
    t = 3.05 s.  Monitoring only the immediate leader, the CAT follower meets the stalled car
    with 25 m of room at 25 m/s; monitoring every vehicle ahead, it started braking in time."""
    L, T, t_out = P.types["CAV"].length, F(12), F(305, 100)
    g_l = S + pt(sh.room_distance(EX, P, "CAT", "CAV", n(25), n(25), n(0)))
    g_stalled = S + F(625, 8) + 20  # Inv of (follower, stalled car) holds at the start
    lead = Trajectory(n(g_l + L), n(25), ((n(0), n(0)),))

    def run(every: bool) -> F:
        x, v, segs = n(0), n(25), []
        for k in range(int(T / P.step)):
            t = n(k * P.step)
            stalled = ("CAV", n(g_stalled) - x, n(0))
            here = ("CAV", lead.position(EX, t) - n(L) - x, n(25))
            ahead = ([here, stalled] if every else [here]) if k * P.step < t_out else [stalled]
            a, _ = sh.command_lane(EX, P, "CAT", v, ahead, n(0))
            segs.append((t, a))
            x, v = sh.step_state(EX, P, x, v, a, n(P.step))
        follow = Trajectory(n(0), n(25), tuple(segs)).clamped(EX, n(P.v_max))
        to_lead = pt(min_gap(EX, lead, follow, n(L), n(0), n(t_out))[0])
        stall = Trajectory(n(g_stalled + L), n(0), ((n(0), n(0)),))
        return min(to_lead, pt(min_gap(EX, stall, follow, n(L), n(0), n(T))[0]))

    assert run(every=True) >= S
    assert run(every=False) < 0


def test_command_lane_without_anyone_ahead_keeps_the_plan() -> None:
    assert sh.command_lane(FLOAT, P, "CAT", 20.0, (), 1.5) == (1.5, None)


def test_rooms_hold_checks_every_piece_pair() -> None:
    # The follower accelerates at 1 from 20 m/s for 4 s, then holds 24 m/s, behind a CAV
    # holding 24 m/s: the room is smallest once it has caught up speed (t = 4).
    L = P.types["CAV"].length
    follow = Trajectory(n(0), n(20), ((n(0), n(1)), (n(4), n(0))))
    x4 = 20 * 4 + F(1, 2) * 16  # the follower's position at t = 4
    need = S + pt(sh.room_distance(EX, P, "CAT", "CAV", n(24), n(24)))  # at t = 4
    for extra, want in ((F(0), True), (F(-1, 100), False)):
        lead = Trajectory(n(x4 - 24 * 4 + need + extra + L), n(24), ((n(0), n(0)),))
        assert sh.rooms_hold(EX, P, lead, follow, n(L), n(0), None, "CAT", "CAV") is want


def test_reach_gap_is_proved_and_a_weaker_one_is_refuted() -> None:
    """The experiment's far-vehicle filter (``shield.reach_gap``) is proved for every type
    pair; without its acceleration terms it is not, and the model is confirmed exactly."""
    from mergeproof.verify.core.reach import prove_reach

    assert [e["status"] for e in prove_reach(P)] == ["proved"] * 4

    def weak(ar, P_, f_type, v_f):  # noqa: ANN001, ANN202 - the signature of reach_gap
        return ar.num(P_.S_safe) + v_f * ar.num(P_.step) + v_f * v_f * ar.num(F(1, 8))

    got = prove_reach(P, weak)
    assert "counterexample" in [e["status"] for e in got]
    assert all(e["values"] is not None for e in got if e["status"] == "counterexample")
