"""Turn a concrete state found by z3 or Hypothesis into a SPEC §4 scenario.

A counterexample of the ``braking`` traffic model (SPEC §7) is a state where some
follower lacks Room_ρ behind its leader at an instant t*.  It is written down with
``actions`` (SPEC §4): the leader of the violating pair brakes at its type's full
decel (Table 1) from t* until it stops (or the horizon).  Only a leader outside the
plan can be scripted (a scripted vehicle is ``MergeState.fixed``: no plan includes it),
so a counterexample whose leader is planned is reported but not written this way.
``braking_scenario`` builds the file and re-checks it exactly: the file's own numbers,
loaded by the scenario loader, must still make ``plan()`` (scripted leader fixed) take
the counterexample's path without planning the leader, and ``recheck.violation`` must
confirm the braking violation on them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from fractions import Fraction

from mergeproof.scenarios.errors import InputError
from mergeproof.scenarios.replay import merge_state
from mergeproof.scenarios.scenario import Scenario, validate
from mergeproof.strategies.arith import FLOAT, ExactArith, Undecided, Undefined
from mergeproof.strategies.controllers import decide_or_fallback, plan
from mergeproof.strategies.params import DEFAULT, Params
from mergeproof.strategies.state import Vehicle

from .core import recheck
from .core.domain import Domain, Shape
from .core.obligations import checks, everyone, physical, position_at, speed_at

LANES = {"R": "ramp", "p": "outer", "pm1": "outer", "pp1": "outer", "q": "inner", "qp1": "inner"}
#: Seconds a braking scenario runs on after the scripted leader has stopped.
AFTER_STOP = 10.0
#: Why a braking counterexample has no action scenario (the counts of ``corners``/``fuzz``).
NOT_WRITTEN = ("leader_planned", "path_changed", "not_confirmed")


def shape_types(shape: Shape) -> dict[str, str | None]:
    return {"R": shape.R, "p": shape.p, "pm1": shape.pm1, "pp1": shape.pp1,
            "q": "CAV" if shape.q else None, "qp1": "CAV" if shape.qp1 else None}


def scenario(name: str, description: str, shape: Shape, values: dict[str, Fraction], horizon: float = 40.0,
             expect: dict[str, str] | None = None, P: Params = DEFAULT,
             actions: dict[str, list[dict]] | None = None) -> dict:
    vehicles = []
    for vid, vtype in shape_types(shape).items():
        if vtype is None:
            continue
        veh: dict = {"id": vid, "type": vtype, "lane": LANES[vid],
                     "x": float(values[f"{vid}.x"]), "v": float(values[f"{vid}.v"])}
        if actions and vid in actions:
            veh["actions"] = actions[vid]
        vehicles.append(veh)
    vehicles.sort(key=lambda v: (v["lane"], -v["x"]))
    obj = {"format": "mergeproof.scenario/1", "name": name, "description": description,
           "horizon": horizon, "target": "R", "params": {}, "vehicles": vehicles}
    if expect:
        obj["expect"] = expect
    return obj


def size(values: dict[str, Fraction]) -> tuple[int, float]:
    """How small a counterexample is: fewer vehicles first, then smaller numbers."""
    return (len(values), float(sum(abs(v) for v in values.values())))


# --------------------------------------------------------------------------------------
# the violating instant of a timed check, exactly


# --------------------------------------------------------------------------------------
# braking counterexamples as action scenarios


@dataclass(frozen=True)
class Brake:
    """The script of a braking counterexample: ``leader`` brakes at ``decel`` from ``t``
    (the instant Room_ρ of ``follower`` fails) for ``duration`` s."""

    leader: str
    follower: str
    t: Fraction
    speed: Fraction  # the leader's predicted speed at t
    decel: Fraction
    duration: Fraction

    def start(self) -> Fraction:
        """t* as written: to the millisecond, not later than t*."""
        return Fraction(math.floor(self.t * 1000), 1000)

    def window(self, horizon: float) -> Fraction:
        """``for`` as written: to the millisecond, long enough to come to rest, inside the horizon."""
        return min(Fraction(math.ceil((self.t - self.start() + self.duration) * 1000), 1000),
                   Fraction(repr(horizon)) - self.start())

    def horizon(self) -> float:
        """Long enough to see the leader stop and what follows it (at least SPEC's 40 s)."""
        return float(max(40, math.ceil(self.t + self.duration + Fraction(AFTER_STOP))))

    def actions(self) -> dict[str, list[dict]]:
        window = self.window(self.horizon())
        step = {"t": float(self.start()), "accel": -float(self.decel), "for": float(window)}
        return {self.leader: [step]}


def braking_script(controller: str, shape: Shape, values: dict[str, Fraction], dom: Domain, P: Params,
                   path: tuple[str, ...], obligation: str, detail: str
                   ) -> tuple[Brake | None, str]:
    """The braking script of a ``braking``-model counterexample (the check ``obligation`` /
    ``detail`` on ``path``), or None and why not: the exact plan, the earliest instant t* at
    which Room_ρ fails, the pair's leader at t* (the vehicle ahead) and its speed there."""
    ar = ExactArith()
    try:
        nb = recheck.neighbourhood(shape, values, ar)
        pl = decide_or_fallback(ar, P, nb, controller)
        if pl.path != path or not pl.vehicles:
            return None, f"the exact run takes path {list(pl.path)}"
        phys = physical(ar, P, pl)
        chk = next((c for c in checks(ar, P, phys, nb, ar.num(dom.post_merge)) if c.traffic == "braking"
                    and c.obligation == obligation and c.detail == detail), None)
        if chk is None or chk.interval is None or chk.pair is None:
            return None, "no such braking check on the exact plan"
        t = recheck.failing_instant(ar, P, phys, nb, chk, values.get("t"))
        if t is None:
            return None, "no instant where Room_rho fails exactly"
        vs = {v.id: v for v in everyone(ar, phys, nb)[0]}
        a, b = (vs[i] for i in chk.pair)
        lead, follow = (b, a) if ar.lt(position_at(ar, a.traj, t), position_at(ar, b.traj, t)) else (a, b)
        if lead.id in {v.id for v in pl.vehicles}:
            return None, (f"leader {lead.id} of the pair {follow.id} -> {lead.id} is planned by "
                          f"{controller}: a scripted vehicle is outside every plan, so no action scenario")
        decel = Fraction(P.types[lead.vtype].decel)
        v = speed_at(ar, lead.traj, t).mid()
        return Brake(lead.id, follow.id, t.mid(), v, decel, v / decel), "ok"
    except (Undecided, Undefined) as e:
        return None, f"exact evaluation failed: {e}"


def file_values(scn: Scenario) -> dict[str, Fraction]:
    """The state a scenario file carries, as the decimals it wrote (exact rationals)."""
    out: dict[str, Fraction] = {}
    for veh in scn.vehicles:
        out[f"{veh.id}.x"], out[f"{veh.id}.v"] = Fraction(repr(veh.x)), Fraction(repr(veh.v))
    return out


def plan_keeps(controller: str, scn: Scenario, path: tuple[str, ...], leader: str, P: Params) -> str | None:
    """None if ``plan()`` on the file's state with its scripted vehicles fixed — over exact
    rationals and over floats, as the replay runs it — takes ``path`` and leaves ``leader``
    alone; else what it does instead."""
    vals = file_values(scn)
    for ar, arith in ((ExactArith(), "exact"), (FLOAT, "float")):
        vehicles = [Vehicle(v.id, v.type, v.lane, ar.num(vals[f"{v.id}.x"]), ar.num(vals[f"{v.id}.v"]))
                    for v in scn.vehicles]
        try:
            pl = plan(merge_state(scn.target, vehicles, P, scn.scripted), controller, P, ar)
        except (Undecided, Undefined) as e:
            return f"plan() ({arith}) fails: {e}"
        if pl.path != path:
            return (f"with {leader} scripted, plan() ({arith}) takes {list(pl.path)} with p = {pl.coop}, "
                    f"not {list(path)}")
        if leader in {v.id for v in pl.vehicles}:
            return f"plan() ({arith}) plans {leader}"
    return None


def braking_scenario(controller: str, name: str, description: str, shape: Shape, values: dict[str, Fraction],
                     dom: Domain, P: Params, path: tuple[str, ...], obligation: str, detail: str
                     ) -> tuple[dict | None, str, str]:
    """A braking counterexample as a scenario with ``actions``, re-checked exactly on the
    file's own numbers.  Returns (scenario or None, outcome, note): outcome "written" or
    one of ``NOT_WRITTEN``; the note says why (it goes into the report)."""
    brake, why = braking_script(controller, shape, values, dom, P, path, obligation, detail)
    if brake is None:
        return None, "leader_planned" if "is planned" in why else "not_confirmed", why
    note = (f"{brake.leader} (leader of {brake.follower}) brakes at -{float(brake.decel):g} m/s^2 from "
            f"t* = {float(brake.t):.3f} s, where Room_rho of {brake.follower} fails, for "
            f"{float(brake.duration):.3f} s (to rest from {float(brake.speed):.3f} m/s)")
    obj = scenario(name, f"{description}; {note}", shape, values, horizon=brake.horizon(), P=P,
                   actions=brake.actions())
    try:
        scn = validate(obj, f"{name}.json")
    except InputError as e:
        return None, "not_confirmed", f"the action scenario is rejected: {e}"
    changed = plan_keeps(controller, scn, path, brake.leader, P)
    if changed is not None:
        return None, "path_changed", changed
    again = dict(file_values(scn), t=brake.t)
    v = recheck.violation(controller, shape, again, dom, P, path, obligation, detail, "braking")
    if not v.confirmed:
        return None, "not_confirmed", f"the file's state is not a braking violation exactly: {v.note}"
    return obj, "written", note
