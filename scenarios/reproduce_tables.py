"""Markdown tables of the reproduction's README (pure, from ``table2.json``): total delay,
safety, merges by path, truck-share sensitivity, and the controller's bookkeeping."""

from __future__ import annotations

from typing import Any

from mergeproof.scenarios.reproduce_rows import split_merges
from mergeproof.scenarios.reproduce_stats import sum_counts

STRATS = ("none", "preemptive")


def fmt(x: Any, nd: int = 2) -> str:
    """A number with ``nd`` decimals, ``–`` for none."""
    return "–" if x is None else f"{x:.{nd}f}"


def seeds_text(n: int) -> str:
    """``seed 0`` / ``seeds 0–(n−1)``; ``no seed`` for n = 0."""
    return "no seed" if n < 1 else "seed 0" if n == 1 else f"seeds 0–{n - 1}"


def count_text(n: int, word: str) -> str:
    return f"{n} {word}" + ("" if n == 1 else "s")


def interval(ci: list[float] | None, nd: int = 1) -> str:
    return "–" if ci is None else f"[{fmt(ci[0], nd)}, {fmt(ci[1], nd)}]"


def both(imp: dict[str, Any], nd: int = 1) -> str:
    """Eq (36) both ways in one cell: per-seed mean / ratio of means."""
    return f"{fmt(imp['per_seed_mean'], nd)} / {fmt(imp['ratio_of_means'], nd)}"


def change(v: dict[str, Any], scale: float = 1.0, nd: int = 2) -> str:
    """``none → preemptive (I per seed / I ratio of means)``."""
    a = None if v["none"] is None else v["none"] * scale
    b = None if v["preemptive"] is None else v["preemptive"] * scale
    return f"{fmt(a, nd)} → {fmt(b, nd)} ({both(v['improvement'])})"


def total_delay_table(doc: dict[str, Any]) -> list[str]:
    lines = ["", "## Total delay: section delay + insertion delay, and unserved demand", "",
             "Per vehicle scheduled in the measured window (`scenarios/experiment/totals.py`): the Eq (33)"
             " delay of the vehicles through the section plus their SUMO `departDelay` (time waiting to be"
             " inserted), averaged over them and then over seeds; *unfinished*: inserted but still in the"
             " section at the end, *unserved*: never inserted (both summed over seeds); *≥ all*: a lower"
             " bound of the mean total delay over every scheduled vehicle (unserved ones count their wait so"
             " far, unfinished ones their insertion delay and the time past t_min already spent).", "",
             "| mainline | ramp | strategy | mainline delay + insertion = total (s) | unfinished / unserved |"
             " ≥ all (s) | ramp delay + insertion = total (s) | unfinished / unserved | ≥ all (s) |",
             "|---|---|---|---|---|---|---|---|---|"]
    for row in doc["rows"]:
        for st in STRATS:
            cells = []
            for o in ("main", "ramp"):
                t = row["total_delay"][st][o]
                cells += [f"{fmt(t['delay'])} + {fmt(t['insertion_delay'])} = {fmt(t['total'])}",
                          f"{t['unfinished']} / {t['unserved']}", fmt(t["total_with_unserved"])]
            lines.append(f"| {row['mainline']} | {row['ramp']} | {st} | " + " | ".join(cells) + " |")
    return lines


def _ssm_cell(row: dict[str, Any], key: str) -> str:
    a, b = row["ssm_conflicts"]["none"], row["ssm_conflicts"]["preemptive"]
    return f"{'–' if a is None else a[key]} / {'–' if b is None else b[key]}"


def _decel(h: dict[str, Any], who: str) -> str:
    return fmt(h[f"{who}_max_decel"], 1) if h[who] else "–"


def safety_table(doc: dict[str, Any]) -> list[str]:
    decel = ", ".join(f"{k} {v}" for k, v in doc.get("decel_limits", {}).items())
    lines = ["", "## Safety: collisions, braking beyond Table 1, TTC conflicts", "",
             f"Braking beyond Table 1: a one-step speed drop beyond the type's decel × step ({decel} m/s²),"
             " counted once per braking episode, split into *controlled* vehicles (every ramp vehicle and,"
             " under preemptive, every vehicle that was ever under a plan) and the *others*."
             " Conflicts: SUMO's ssm device on every vehicle, encounters whose minimum TTC fell below"
             f" 1.5 s in the measured window, each pair once (`scenarios/experiment/ssm.py`), over"
             f" {seeds_text(doc.get('ssm_seeds', 0))}; *with controlled*: those involving a controlled"
             " vehicle.", "",
             "| mainline | ramp | collisions (none / pre) | hard braking, controlled (none / pre) |"
             " hard braking, others (none / pre) | max decel controlled / others, pre (m/s²) |"
             " TTC < 1.5 s conflicts (none / pre) | with controlled (none / pre) | min TTC (none / pre, s) |",
             "|---|---|---|---|---|---|---|---|---|"]
    for row in doc["rows"]:
        c, h = row["collisions"], row["hard_braking"]
        hp = h["preemptive"]
        ttc = " / ".join(fmt(None if x is None else x["min_ttc"]) for x in
                         (row["ssm_conflicts"]["none"], row["ssm_conflicts"]["preemptive"]))
        hn = h["none"]
        lines.append(f"| {row['mainline']} | {row['ramp']} | {c['none']} / {c['preemptive']} |"
                     f" {hn['controlled']} / {hp['controlled']} | {hn['other']} / {hp['other']} |"
                     f" {_decel(hp, 'controlled')} / {_decel(hp, 'other')} |"
                     f" {_ssm_cell(row, 'conflicts')} | {_ssm_cell(row, 'controlled')} | {ttc} |")
    return lines


def stops_table(doc: dict[str, Any]) -> list[str]:
    lines = ["", "## Ramp vehicles at rest on the acceleration lane", "",
             "A ramp vehicle at rest (v ≤ 0.1 m/s, SUMO's halting speed) between x = 0 and L_b in the"
             " measured window; *with a gap*: at rest while the outer lane had a gap it could take — R,"
             " put into the outer lane where it stood and speeding up from rest, would keep the shield's"
             " Room_ρ with both neighbours (at their speeds) at every instant"
             " (`scenarios/experiment/stops.py`). Vehicles / seconds, summed over seeds.", "",
             "| mainline | ramp | at rest, none | at rest, pre | with a gap, none | with a gap, pre |",
             "|---|---|---|---|---|---|"]
    rows = [row for row in doc["rows"] if "ramp_stops" in row]  # a table2 from before the field: none
    for row in rows:
        st = row["ramp_stops"]
        cells = [f"{st[s][k]} / {fmt(st[s][k2], 1)} s" for k, k2 in
                 (("vehicles", "seconds"), ("with_gap_vehicles", "with_gap_seconds")) for s in STRATS]
        lines.append(f"| {row['mainline']} | {row['ramp']} | " + " | ".join(cells) + " |")
    return lines if rows else []


def merges_table(doc: dict[str, Any]) -> list[str]:
    lines = ["", "## Merges by case path (preemptive, summed over seeds)", "",
             "Every merge is made on an adopted plan and counted by its case path (`control.merged_paths`):"
             " *proved cooperative* is any path of the cooperative cases, *proved gap acceptance* the path"
             " `gap.accept` (SPEC §2).", "",
             "| mainline | ramp | merges | proved cooperative | proved gap acceptance | gap acceptance % |"
             " paths |",
             "|---|---|---|---|---|---|---|"]
    for row in doc["rows"]:
        paths = row["merges"]
        sp = split_merges(paths)
        n = sum(paths.values())
        share = 100.0 * sp["gap_accept"] / n if n else None
        ps = ", ".join(f"`{k}` {v}" for k, v in sum_counts([paths]).items()) or "–"
        lines.append(f"| {row['mainline']} | {row['ramp']} | {n} | {sp['cooperative']} | {sp['gap_accept']} |"
                     f" {fmt(share, 1)} | {ps} |")
    return lines


def sensitivity_table(doc: dict[str, Any]) -> list[str]:
    sens = doc.get("sensitivity") or []
    if not sens:
        return []
    s0 = sens[0]
    fewer = (f" (fewer than its {doc['seeds']}, to keep the full run short)"
             if s0["seeds"] < doc["seeds"] else "")
    lines = ["", f"## Truck-share sensitivity ({s0['mainline']}/{s0['ramp']}, {seeds_text(s0['seeds'])})", "",
             f"Both strategies at truck shares {', '.join(str(s['truck_share']) for s in sens)}, on"
             f" {seeds_text(s0['seeds'])} of the main table{fewer}; the row at the main table's share"
             " reuses its runs. Cells: none → preemptive (I % per seed / ratio of means); conflicts over"
             f" {seeds_text(min(doc.get('ssm_seeds', 0), s0['seeds']))}.", "",
             "| truck share | mainline delay (s) | ramp delay (s) | throughput (veh/h) |"
             " total delay mainline / ramp, ≥ all (none → pre, s) | hard braking controlled (none / pre) |"
             " TTC < 1.5 s conflicts (none / pre) | merges cooperative / gap acceptance |",
             "|---|---|---|---|---|---|---|---|"]
    for s in sens:
        t = s["total_delay"]
        tot = " / ".join(f"{fmt(t['none'][o]['total_with_unserved'])} →"
                         f" {fmt(t['preemptive'][o]['total_with_unserved'])}" for o in ("main", "ramp"))
        h = s["hard_braking"]
        sp = split_merges(s["merges"])
        lines.append(f"| {s['truck_share']} | {change(s['mainline_delay'])} | {change(s['ramp_delay'])} |"
                     f" {change(s['throughput'], 1.0, 0)} | {tot} |"
                     f" {h['none']['controlled']} / {h['preemptive']['controlled']} |"
                     f" {_ssm_cell(s, 'conflicts')} |"
                     f" {sp['cooperative']} / {sp['gap_accept']} |")
    return lines


def bookkeeping_table(doc: dict[str, Any]) -> list[str]:
    """Every integer counter of the preemptive driver (``control``), one line per counter."""
    rows = doc["rows"]
    names: list[str] = []
    for row in rows:
        names += [k for k, v in row["control"].items()
                  if isinstance(v, int | float) and not isinstance(v, bool) and k not in names]
    lines = ["", "## Controller bookkeeping (preemptive, summed over seeds)", "",
             "Every counter of the driver's `control` block (defined in `scenarios/experiment/stats.py`"
             " and the package docstring of `scenarios/experiment/`), per combination.", "",
             "| counter | " + " | ".join(f"{r['mainline']}/{r['ramp']}" for r in rows) + " |",
             "|---|" + "---|" * len(rows)]
    for k in names:
        lines.append(f"| {k} | " + " | ".join(str(r["control"].get(k, "–")) for r in rows) + " |")
    return lines


def shield_table(doc: dict[str, Any]) -> list[str]:
    """The proved shield's interventions and the decisions outside the proofs' domain."""
    rows = doc["rows"]
    reasons = list(rows[0]["control"].get("shield", {})) if rows else []
    lines = ["", "## The shield and the proofs' domain (preemptive, summed over seeds)", "",
             "Interventions of the runtime shield of `strategies/shield.py` (SPEC §7) by reason"
             " (`stats.SHIELD_REASONS`); plans handed back; vehicle-steps braked at b_f; decisions on"
             " states outside `strategies.domain.in_domain` (SPEC §3), and adopted plans decided on"
             " them.", "",
             "| mainline | ramp | " + " | ".join(reasons) + " | handed back | brake steps |"
             " decisions outside / total | adopted outside / adopted |",
             "|---|---|" + "---|" * (len(reasons) + 4)]
    for row in rows:
        k = row["control"]
        cells = " | ".join(str(k["shield"][r]) for r in reasons)
        g = {n: k.get(n, "–") for n in ("handed_back", "shield_brake_steps", "out_of_domain", "decisions",
                                         "adopted_out_of_domain", "adopted")}
        lines.append(f"| {row['mainline']} | {row['ramp']} | {cells} | {g['handed_back']} |"
                     f" {g['shield_brake_steps']} | {g['out_of_domain']} / {g['decisions']} |"
                     f" {g['adopted_out_of_domain']} / {g['adopted']} |")
    return lines


def reasons_table(doc: dict[str, Any]) -> list[str]:
    lines = ["", "## Why decisions end in fallback (first failing check of the §3.2.1 candidate p)", "",
             "`fail_reasons`: for every decision without an adoptable plan, the first condition of"
             " `strategies.safety` (or `Infeasible` requirement of `strategies.cases`) that the §3.2.1"
             " candidate p fails; the path names the case.", "",
             "| mainline | ramp | most frequent reasons (count) |", "|---|---|---|"]
    for row in doc["rows"]:
        top = list(row["control"].get("fail_reasons", {}).items())[:5]
        cell = "; ".join(f"{k} ({v})" for k, v in top) or "–"
        lines.append(f"| {row['mainline']} | {row['ramp']} | {cell} |")
    return lines
