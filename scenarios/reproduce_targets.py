"""Issue 10's targets beside what the run measured, and for each one missed the mechanism
in numbers — generated from ``table2.json`` (and the experiment's own constants) alone."""

from __future__ import annotations

from typing import Any

from mergeproof.scenarios.experiment.decide import REPLAN_PERIOD
from mergeproof.scenarios.experiment.stops import takeable
from mergeproof.scenarios.reproduce_tables import fmt, interval
from mergeproof.strategies.params import DEFAULT, Params

FULL_RUN_S = 15 * 60  # the full run's wall-time target
RATIO = 2.0  # controlled traffic's wall time at most this many times uncontrolled's
LOW_FLOW = 1000  # veh/h/lane: where preemptive is to be no worse than none


def gap_from_rest(P: Params, r_type: str, f_type: str, v_f: float) -> float:
    """The smallest bumper gap (m) behind R at rest on the acceleration lane that a follower
    of ``f_type`` at ``v_f`` m/s may leave for R to take (``stops.takeable``, no leader)."""
    types = {"R": r_type, "f": f_type}
    lo, hi = 0.0, 5000.0
    for _ in range(50):
        mid = (lo + hi) / 2
        lo, hi = (lo, mid) if takeable(P, types, "R", 0.0, [(-mid, v_f, "f")]) else (mid, hi)
    return hi - float(P.types[r_type].length)


def _row(target: str, measured: str, met: bool) -> str:
    return f"| {target} | {measured} | {'met' if met else '**not met**'} |"


def _no_worse(row: dict[str, Any], name: str) -> tuple[bool, str]:
    d = row[name]
    imp = d["improvement"]
    ok = imp["ratio_of_means"] is not None and imp["ratio_of_means"] >= 0
    return ok, (f"{row['mainline']}/{row['ramp']}: {fmt(d['none'])} → {fmt(d['preemptive'])} s"
                f" (I {fmt(imp['ratio_of_means'], 1)} % {interval(imp['ratio_ci95'])})")


def targets(doc: dict[str, Any], P: Params = DEFAULT) -> list[str]:
    rows = doc["rows"]
    low = [r for r in rows if r["mainline"] == LOW_FLOW]
    out = ["", "## Issue 10's targets (generated)", "",
           "A delay is *no worse* when preemptive's ratio-of-means improvement is ≥ 0 (the"
           " interval is beside it).", "",
           "| target | measured | |", "|---|---|---|"]
    missed: list[str] = []
    for name, label in (("mainline_delay", "mainline"), ("ramp_delay", "ramp")):
        res = [_no_worse(r, name) for r in low]
        ok = all(m for m, _ in res)
        out.append(_row(f"{label} delay at {LOW_FLOW} veh/h/lane no worse than none",
                        "; ".join(t for _, t in res), ok))
        if not ok and name == "ramp_delay":
            missed.append(_ramp_mechanism(low, P))
    stops = [r["ramp_stops"]["preemptive"] for r in rows if "ramp_stops" in r]
    if stops:
        n, s = sum(x["with_gap_vehicles"] for x in stops), sum(x["with_gap_seconds"] for x in stops)
        out.append(_row("no ramp vehicle at rest while the outer lane has a gap it could take",
                        f"{n} vehicles, {fmt(s, 1)} s", n == 0))
        if n:
            brief = s / n <= 2 * REPLAN_PERIOD
            missed.append(f"- **Stops with a gap.** {fmt(s / n, 1)} s per such vehicle on average, against"
                          f" one decision every {REPLAN_PERIOD:g} s for a ramp vehicle without a plan"
                          + (": most of these gaps come and go between two decisions" if brief else "")
                          + "; a gap that lasts is refused by a check `stops` leaves out (the lane end,"
                          " Eq (15), the rest of the state, the plans already running).")
    col = sum(r["collisions"]["preemptive"] for r in rows)
    hb = sum(r["hard_braking"]["preemptive"]["controlled"] for r in rows)
    out.append(_row("0 collisions", str(col), col == 0))
    out.append(_row("0 braking beyond Table 1 decel by controlled vehicles", str(hb), hb == 0))
    if hb:
        where = ", ".join(f"{r['mainline']}/{r['ramp']}: {h['controlled']} (up to"
                          f" {fmt(h['controlled_max_decel'], 1)} m/s²)"
                          for r in rows if (h := r["hard_braking"]["preemptive"])["controlled"])
        missed.append(f"- **Hard braking.** {where}. Plans, the shield and `fallback` command at"
                      " most Table 1 decel: such braking comes from SUMO's own car-following alone —"
                      " IDM after a release, or SUMO's safe speed lowering a waiting ramp vehicle's"
                      " fallback speed behind a ramp vehicle ahead.")
    missed += _cost(doc, rows, out)
    if missed:
        out += ["", "Mechanisms of the targets not met:", "", *missed]
    return out


def _ramp_mechanism(low: list[dict[str, Any]], P: Params) -> str:
    parts = []
    for r in low:
        st = r.get("ramp_stops", {})
        pre, none = st.get("preemptive", {}), st.get("none", {})
        v = r["mainline_speed"]["preemptive"]
        spacing = 3600.0 * v / r["mainline"]
        parts.append(f"{r['mainline']}/{r['ramp']}: {pre.get('vehicles', '?')} ramp vehicles at rest on"
                     f" the acceleration lane for {fmt(pre.get('seconds'), 0)} s (none:"
                     f" {none.get('vehicles', '?')}, {fmt(none.get('seconds'), 0)} s); mean spacing"
                     f" {fmt(spacing, 0)} m at {fmt(v, 1)} m/s")
    v = low[0]["mainline_speed"]["preemptive"] if low else float(P.v_max)
    need = {t: gap_from_rest(P, t, "CAV", v) for t in P.types}
    gaps = ", ".join(f"{t} {fmt(g, 0)} m" for t, g in need.items())
    reasons = {}
    for r in low:
        for k, n in r["control"]["fail_reasons"].items():
            reasons[k] = reasons.get(k, 0) + n
    top = max(reasons.items(), key=lambda kv: kv[1], default=None)
    total = sum(reasons.values())
    why = (f"; the most frequent reason a decision fell back: `{top[0]}` ({top[1]} of {total})"
           if top else "")
    return (f"- **Ramp delay.** {'; '.join(parts)}. From rest, R needs a bumper gap of {gaps} ahead"
            f" of a CAV follower at {fmt(v, 1)} m/s (`stops.takeable`): far more than the mean"
            f" spacing{why}.")


def _cost(doc: dict[str, Any], rows: list[dict[str, Any]], out: list[str]) -> list[str]:
    rs = doc.get("run_seconds") or {}
    wall = doc.get("wall_s")
    missed = []
    if wall is not None:
        out.append(_row(f"full run ≤ {FULL_RUN_S // 60} min", f"{fmt(wall, 0)} s on 2 workers",
                        wall <= FULL_RUN_S))
    pre, none = (rs.get(k, {}).get("mean_s") for k in ("preemptive", "none"))
    if pre is None or not none:
        return missed
    ratio = pre / none
    out.append(_row(f"controlled run ≤ {RATIO:g}× the uncontrolled one", f"{fmt(ratio, 1)}×"
                    f" ({fmt(pre, 1)} / {fmt(none, 1)} s per run)", ratio <= RATIO))
    if ratio > RATIO or (wall is not None and wall > FULL_RUN_S):
        # Over every seed of the main table (the rows sum them), with and without the ssm
        # device: the run times above leave the ssm runs out, so no per-decision cost is
        # derived from the two.
        decisions = sum(r["control"]["decisions"] for r in rows) / max(doc["seeds"] * len(rows), 1)
        missed.append(f"- **Cost.** A preemptive run of the main table makes {fmt(decisions, 0)} decisions"
                      " on average, each a whole-state `plan()` over floats in Python (every"
                      " candidate's and every gap's plan checked against every vehicle of the state),"
                      f" where SUMO alone runs the uncontrolled run in {fmt(none, 1)} s.")
    return missed
