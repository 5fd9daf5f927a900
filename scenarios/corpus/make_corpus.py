"""Search, deterministically, for the regression corpus (run by hand; the JSON files are the artefact).

    .venv/bin/python scenarios/corpus/make_corpus.py [--replay] [--write]

For every SPEC §2 case path it draws states around a cooperative vehicle p placed so
that it arrives near R's merging point at about R's merge time (§3.2.1), with fixed
seeds, and keeps the first states (in seed order) whose ``reference`` path
(``strategies.controllers.plan`` over floats) is the wanted one.  With ``--replay`` it
replays the candidates in SUMO with each controller and keeps, per wanted path, the
first one whose ``reference`` replay is ``safe``; ``--write`` writes those files with
the measured verdicts as ``expect`` and regenerates ``README.md``.
"""

from __future__ import annotations

import argparse
import json
import random
import sys
from fractions import Fraction
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parents[1]))

from mergeproof.scenarios.replay import Replayer, merge_state  # noqa: E402
from mergeproof.scenarios.scenario import Scenario, ScenarioVehicle, save, validate  # noqa: E402
from mergeproof.strategies.arith import FLOAT, ExactArith, Undecided, Undefined  # noqa: E402
from mergeproof.strategies.controllers import plan  # noqa: E402
from mergeproof.strategies.params import DEFAULT, TYPES  # noqa: E402
from mergeproof.strategies.safety import failing  # noqa: E402
from mergeproof.strategies.state import MergeState, Vehicle, ramp_arrival  # noqa: E402

HORIZON = 40.0

# name -> (wanted reference path, paper: True the same path, False another one, None either)
WANTED: dict[str, tuple[tuple[str, ...], bool | None]] = {
    "lc-direct-gap-ok": (("lc.direct", "gap.ok"), True),
    "lc-direct-gap-no-leader": (("lc.direct", "gap.no_leader"), True),
    "lc-direct-gap-no-leader-follow-decel": (("lc.direct", "gap.no_leader", "gap.follow_decel"), False),
    "lc-direct-gap-lead-accel": (("lc.direct", "gap.lead_accel"), False),
    "lc-direct-gap-follow-decel": (("lc.direct", "gap.follow_decel"), False),
    "lc-direct-gap-both": (("lc.direct", "gap.both"), None),
    "lc-rear-yields-gap-ok": (("lc.rear_yields", "gap.ok"), True),
    "lc-rear-yields-gap-follow-decel": (("lc.rear_yields", "gap.follow_decel"), None),
    "lc-front-speeds-gap-ok": (("lc.front_speeds", "gap.ok"), True),
    "lc-front-speeds-gap-lead-accel": (("lc.front_speeds", "gap.lead_accel"), None),
    "adjust-p": (("adjust.p",), None),
    "ramp-adjust": (("ramp.adjust",), True),
    "ramp-adjust-follow-decel": (("ramp.adjust", "ramp.follow_decel"), False),
    "catcat-ramp-adjust": (("catcat.ramp_adjust",), True),
    "catcat-ramp-adjust-follow-decel": (("catcat.ramp_adjust", "ramp.follow_decel"), False),
    "cav-ramp-adjust": (("cav.ramp_adjust",), True),
    "cav-ramp-adjust-follow-decel": (("cav.ramp_adjust", "ramp.follow_decel"), False),
    "fallback": (("fallback",), False),
    "gap-accept": (("gap.accept",), False),
}


def r2(x: float) -> float:
    return round(x, 2) + 0.0


def draw(rng: random.Random, family: str) -> list[ScenarioVehicle]:
    """One state of a family: R, p at about R's merge timing, optional neighbours."""
    r_type = "CAV" if family == "cav" else "CAT"
    p_type = "CAT" if family == "catcat" else "CAV"
    if family == "fallback":
        r_type = rng.choice(["CAV", "CAT"])
    R = ScenarioVehicle("R", r_type, "ramp", r2(rng.uniform(-250, -40)), r2(rng.uniform(10, 16.6)))
    v_p = r2(rng.uniform(17.5, 27))
    if family == "fallback":
        R = ScenarioVehicle("R", r_type, "ramp", r2(rng.uniform(-250, -40)), r2(rng.uniform(16, 22)))
        v_p = r2(rng.uniform(15.5, 21))
    if family == "accept":  # R on the acceleration lane: gap.accept merges there, not at x = 0
        R = ScenarioVehicle("R", rng.choice(["CAV", "CAT"]), "ramp", r2(rng.uniform(10, 80)),
                            r2(rng.uniform(12, 22)))
        v_p = r2(rng.uniform(15.5, 21))
    _, t_r, x_m = ramp_arrival(FLOAT, DEFAULT, Vehicle("R", R.type, R.lane, R.x, R.v), v_p)
    x_p = r2(x_m - v_p * t_r + rng.uniform(-12, 12))
    L_p = float(TYPES[p_type].length)
    out = [R, ScenarioVehicle("p", p_type, "outer", x_p, v_p)]
    heavy = family in ("heavy", "catcat", "cav")
    if rng.random() < (0.9 if heavy else 0.6):
        gap = rng.uniform(2, 40 if heavy else 70)
        t = rng.choice(["CAV", "CAT"])
        out.append(ScenarioVehicle("pm1", t, "outer", r2(x_p + gap + float(TYPES[t].length)),
                                   r2(min(27.7, max(15, v_p + rng.uniform(-3, 3))))))
    if rng.random() < (0.9 if heavy else 0.7):
        gap = rng.uniform(2, 40 if heavy else 60)
        t = rng.choice(["CAV", "CAT"])
        out.append(ScenarioVehicle("pp1", t, "outer", r2(x_p - L_p - gap),
                                   r2(min(27.7, max(15, v_p + rng.uniform(-3, 4))))))
    if p_type == "CAV" and family in ("any", "lc"):
        if rng.random() < 0.7:
            s_f = rng.uniform(-6, 15)
            out.append(ScenarioVehicle("q", "CAV", "inner", r2(x_p + 5 + s_f), r2(rng.uniform(v_p, 27.7))))
        if rng.random() < 0.7:
            s_b = rng.uniform(-6, 15)
            v = r2(rng.uniform(v_p, 27.7))
            out.append(ScenarioVehicle("qp1", "CAV", "inner", r2(x_p - L_p - s_b), v))
    return out


def plain(v: ScenarioVehicle) -> dict:
    """A vehicle as the format writes it (the corpus scripts no vehicle)."""
    return {"id": v.id, "type": v.type, "lane": v.lane, "x": v.x, "v": v.v}


def to_scenario(name: str, vehicles: list[ScenarioVehicle], description: str = "",
                expect: dict[str, str] | None = None) -> Scenario | None:
    doc = {"format": "mergeproof.scenario/1", "name": name, "description": description, "horizon": HORIZON,
           "target": "R", "vehicles": [plain(v) for v in vehicles], "expect": expect or {}}
    try:
        return validate(doc, name)
    except Exception:
        return None


def state_of(scn: Scenario, exact: bool = False, noise: random.Random | None = None) -> MergeState:
    def num(x: float) -> float | Fraction:
        if exact:
            return Fraction(str(x))
        return x * (1 + noise.uniform(-1e-13, 1e-13)) if noise is not None else x

    vs = [Vehicle(v.id, v.type, v.lane, num(v.x), v.v if exact is False else Fraction(str(v.v)))
          for v in scn.vehicles]
    return merge_state(scn.target, vs, DEFAULT)


def paths(scn: Scenario) -> tuple[tuple[str, ...], tuple[str, ...]] | None:
    """(reference path, paper path) over floats (None: a formula is undefined)."""
    st = state_of(scn)
    try:
        return plan(st, "reference", DEFAULT, FLOAT).path, plan(st, "paper", DEFAULT, FLOAT).path
    except Undefined:
        return None


NOISE_SAMPLES = 16


def exact_ok(scn: Scenario, ref: tuple[str, ...]) -> bool:
    """The exact path (Fraction of the decimals) is the float one and its plan passes
    reference's own check exactly (no ``Undecided`` tie)."""
    try:
        ex = ExactArith()
        pe = plan(state_of(scn, exact=True), "reference", DEFAULT, ex)
        return pe.path == ref and not failing(ex, DEFAULT, pe)
    except (Undefined, Undecided):
        return False


def stability(scn: Scenario, ref: tuple[str, ...]) -> int:
    """How many of NOISE_SAMPLES relative position perturbations of 1e-13 (what SUMO's
    positions carry) keep the reference path.  reference plans gaps to exactly
    S_safe + plan_margin and checks them against the same number, so over floats a
    plan on that boundary is accepted or rejected by rounding."""
    noise = random.Random(scn.name)
    out = 0
    for _ in range(NOISE_SAMPLES):
        try:
            out += plan(state_of(scn, noise=noise), "reference", DEFAULT, FLOAT).path == ref
        except Undefined:
            pass
    return out


def initial_gaps_ok(vs: list[ScenarioVehicle]) -> bool:
    """The proof domain's premise: initial same-lane gaps >= S_safe."""
    for lane in ("outer", "inner", "ramp"):
        row = sorted((v for v in vs if v.lane == lane), key=lambda v: v.x)
        for f, lead in zip(row, row[1:], strict=False):
            if lead.x - float(TYPES[lead.type].length) - f.x < float(DEFAULT.S_safe):
                return False
    return True


FAMILY = {"ramp-adjust": "heavy", "ramp-adjust-follow-decel": "heavy", "catcat": "catcat", "cav": "cav",
          "fallback": "fallback", "gap-accept": "accept"}


def family_of(name: str) -> str:
    for k, v in FAMILY.items():
        if name.startswith(k):
            return v
    return "lc"


def search(per_case: int, tries: int) -> dict[str, list[tuple[Scenario, tuple, tuple]]]:
    found: dict[str, list[tuple[Scenario, tuple, tuple]]] = {n: [] for n in WANTED}
    for name in sorted(WANTED):
        want, same = WANTED[name]
        rng = random.Random(f"mergeproof-corpus-{name}")
        for _ in range(tries):
            if len(found[name]) >= per_case:
                break
            vs = draw(rng, family_of(name))
            if not initial_gaps_ok(vs):
                continue
            scn = to_scenario(name, vs)
            if scn is None:
                continue
            pr = paths(scn)
            if pr is None or pr[0] != want or (same is not None and (pr[1] == want) != same):
                continue
            if not exact_ok(scn, want):
                continue
            found[name].append((scn, pr[0], pr[1]))
        # most stable first, then seed order
        found[name] = sorted(found[name], key=lambda c: -stability(c[0], c[1]))
    return found


NOTES = {
    "lc.direct": "paper: p changes lanes at once (t = 0) and q, q+1 keep their speeds (Ref-1)",
    "lc.rear_yields": "paper: Eq (4) as printed, q+1 may end faster than p (Ref-2)",
    "lc.front_speeds": "paper: Eq (5)-(6) as printed, q may end slower than p (Ref-3)",
    "gap.lead_accel": "paper: Eq (9) a = dS/t_r (m/s, not m/s^2) moves p-1 only dS t_r/2 further (Ref-4)",
    "gap.follow_decel": "paper: Eq (12) a = dS/t_r moves p+1 back only dS t_r/2 (Ref-4)",
    "gap.both": "paper: Eq (9) and (12) a = dS/t_r (Ref-4)",
    "adjust.p": "paper: Eq (22)-(23) without end-speed matching of p, p+1 (Ref-6) or p-1 (Ref-7)",
    "ramp.adjust": "paper: Eq (27) takes the largest a', unbounded by R's maximum acceleration (Ref-8)",
    "catcat.ramp_adjust": "paper: Eq (32) takes the largest a', unbounded by R's max acceleration (Ref-8)",
    "cav.ramp_adjust": "paper: Eq (27) with L_CAV takes the largest a', unbounded by R's accel (Ref-8)",
    "ramp.follow_decel": "paper: Eq (30), p+1 may end faster than R (Ref-5)",
}


def describe(scn: Scenario, ref: tuple, pap: tuple, res: dict[str, dict]) -> str:
    text = f"reference path: {json.dumps(list(ref))}; paper path: {json.dumps(list(pap))}."
    coop = {c: plan(state_of(scn), c, DEFAULT, FLOAT).coop for c in ("reference", "paper")}
    if coop["reference"] is not None:
        text += f" Cooperative vehicle: {coop['reference']} (reference), {coop['paper']} (paper)."
    if ref == ("fallback",):
        text += (f" No candidate p and no gap of the outer lane gives reference a feasible plan at t = 0;"
                 f" R keeps its speed and is re-planned every second; the replay's path is"
                 f" {json.dumps(res['reference']['path'])}.")
    if ref == ("gap.accept",):
        text += " No candidate p gives reference a feasible plan; R merges into a gap that is safe as it is."
    if ref == pap:
        text += " paper and reference take the same path."
    p_res = res["paper"]
    if p_res["verdict"] != res["reference"]["verdict"]:
        mg = p_res["min_gap"]
        text += (f" paper's replay is {p_res['verdict']} (min gap {mg['value']} m, {mg['follower']} behind"
                 f" {mg['leader']} at t = {mg['time']} s).")
        paper_plan = plan(state_of(scn), "paper", DEFAULT, FLOAT)
        if not paper_plan.feasible:
            text += f" paper's formulas are undefined here ({paper_plan.note}), so it plans nothing."
        else:
            broken = failing(FLOAT, DEFAULT, paper_plan)
            if broken:
                text += f" paper's plan breaks reference's checks {', '.join(broken)}."
        notes = [NOTES[c] for c in pap if c in NOTES]
        if notes:
            text += " " + "; ".join(notes) + "; and it plans gaps to S_safe itself, with no margin (Ref-10)."
    return text


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--replay", action="store_true")
    ap.add_argument("--write", action="store_true")
    ap.add_argument("--per-case", type=int, default=6)
    ap.add_argument("--tries", type=int, default=40000)
    args = ap.parse_args()
    found = search(args.per_case, args.tries)
    for name in sorted(found):
        print(f"{name:40s} {len(found[name])} candidates", flush=True)
    if not args.replay:
        return 0
    chosen: dict[str, tuple[Scenario, tuple, tuple, dict]] = {}
    with Replayer() as rp:
        for name in sorted(found):
            for scn, ref, pap in found[name]:
                res = {c: rp.run(scn, c) for c in ("reference", "paper", "none")}
                got = tuple(res["reference"]["path"])
                same_path = got == ref or (ref == ("fallback",) and got[:1] == ref and len(got) > 1)
                ok = res["reference"]["verdict"] == "safe" and same_path
                print(f"  {name}: stab={stability(scn, ref)} ref={res['reference']['verdict']} "
                      f"{res['reference']['path']} "
                      f"div={res['reference']['plan_divergence_m']} paper={res['paper']['verdict']} "
                      f"none={res['none']['verdict']}", flush=True)
                if res["reference"]["verdict"] != "safe":
                    print(f"    NOT SAFE (reference): {json.dumps([plain(v) for v in scn.vehicles])}")
                if not ok:
                    continue
                chosen[name] = (scn, ref, pap, res)
                break
            else:
                print(f"  {name}: no candidate with a safe reference replay", flush=True)
    if not args.write:
        return 0
    rows = []
    for name in sorted(chosen):
        scn, ref, pap, res = chosen[name]
        expect = {c: res[c]["verdict"] for c in ("reference", "paper", "none")}
        out = to_scenario(name, list(scn.vehicles), describe(scn, ref, pap, res), expect)
        assert out is not None
        save(out, HERE / f"{name}.json")
        rows.append(f"| `{name}.json` | `{' → '.join(ref)}` | `{' → '.join(pap) or '—'}` | "
                    f"{expect['reference']} | {expect['paper']} | {expect['none']} |")
    fb = [f"`{n}.json` ({' → '.join(chosen[n][3]['reference']['path'])})" for n in sorted(chosen)
          if "fallback" in chosen[n][3]["reference"]["path"]]
    readme = [
        "# Regression corpus",
        "",
        "Hand-made scenarios (SPEC §4) that together reach every SPEC §2 case id with the `reference`",
        "controller. Found by `make_corpus.py` (deterministic: fixed seeds, sorted output; run by hand with",
        "`--replay --write`); each file's `expect` holds the verdicts measured by replaying it in SUMO with",
        "`scenarios.replay.replay_scenario`. `tests/test_controllers.py` pins the paths,",
        "`tests/test_corpus_replay.py` the verdicts.",
        "",
        'Selection: a state is kept only if its `reference` path is the same over floats and exactly',
        '(`Fraction(str(x))`), its exact plan passes `strategies.safety` exactly, and its reference replay',
        'is `safe` and takes that path; among those, the ones whose path survives relative position noise',
        'of 1e-13 (what SUMO reports back) come first. `reference` plans some gaps to exactly',
        'S_safe + plan_margin and checks them against the same number, so over floats such a plan is',
        'accepted or rejected by rounding (reported to the lead). Vehicle ids name the role each vehicle',
        'was drawn for; the description names the cooperative vehicle p each controller actually chose.',
        f"Reference replays with `fallback` in their path: {', '.join(fb) or 'none'}.",
        "",
        "| file | reference path | paper path | reference | paper | none |",
        "|---|---|---|---|---|---|",
        *rows,
        "",
    ]
    (HERE / "README.md").write_text("\n".join(readme), encoding="utf-8")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
