"""Markdown renderings of the ``mergeproof check`` result, for a person."""

from __future__ import annotations

from .core.obligations import OBLIGATIONS, TRAFFIC

MARK = {"proved": "proved", "counterexample": "**CE**", "unknown": "unknown"}


def _matrix(proof: dict) -> list[str]:
    """Status per path and obligation; each gap.* obligation has a column per traffic
    model (SPEC §7): the gap in ``constant``, the follower's Room_ρ in ``braking``."""
    obs = [o for o in OBLIGATIONS if o not in ("coverage", "vacuity", "shield", "merge.proved")]
    cols = [(o, t) for o in obs for t in (TRAFFIC if o.startswith("gap.") else TRAFFIC[:1])]
    rows: dict[tuple[str, ...], dict[tuple[str, str], str]] = {}
    for e in proof["obligations"]:
        if e["id"] in obs:
            rows.setdefault(tuple(e["path"]), {})[e["id"], e.get("traffic", "constant")] = e["status"]
    head = [f"{o} ({t})" if o.startswith("gap.") else o for o, t in cols]
    out = ["| path | " + " | ".join(head) + " |", "|---|" + "---|" * len(cols)]
    for path in sorted(rows):
        cells = [MARK.get(rows[path].get(c, ""), "—") for c in cols]
        out.append(f"| {' > '.join(path)} | " + " | ".join(cells) + " |")
    return out


def _shield(proof: dict) -> list[str]:
    sh = [e for e in proof["obligations"] if e["id"] == "shield"]
    if not sh:
        return []
    out = ["### `shield` (braking model)", "",
           "The runtime shield of `strategies/shield.py`, proved in `verify/core/shield.py` for every "
           "(follower, leader) type pair and every instant of a step; the replay runs it for every planned "
           "vehicle (DEVIATIONS Ref-12).  In the braking model each gap.* obligation states the follower's "
           "Room_ρ along the predicted motion (room lemma below): the shield then stays silent while traffic "
           "behaves as predicted and, by this proof, keeps S_safe whatever it does instead.", "",
           "| part | follower behind leader | status | seconds |", "|---|---|---|---|"]
    out += [f"| {e['part']} | {e['follower']} behind {e['leader']} | {MARK[e['status']]} | {e['seconds']} |"
            for e in sh]
    return out + [""]


def _merge_proved(proof: dict) -> list[str]:
    mp = [e for e in proof["obligations"] if e["id"] == "merge.proved"]
    return [f"### `merge.proved`: {mp[0]['status']}", "", mp[0].get("note", ""), ""] if mp else []


def _lemmas(proof: dict) -> list[str]:
    lem = proof.get("lemmas", [])
    if not lem:
        return []
    ok = sum(1 for e in lem if e["status"] == "proved")
    out = [f"### pair and room lemmas: {ok} of {len(lem)} parts proved", "",
           "What carries a plan's checks to whole states and to every instant "
           "(README, \"Whole states\").", ""]
    out += [f"- `{e['id']}` {e['detail']}: {e['status']}" for e in lem if e["status"] != "proved"]
    return out + [""]


def _replay_index(result: dict, ctl: str) -> dict[str, dict]:
    return {r["scenario"]: r for r in result["replays"]["corners"].get(ctl, [])}


def verification(result: dict) -> str:
    me = result.get("controller", "reference")  # the controller checked
    pre = "reference_" if me == "reference" else ""
    proof = result["proof"]
    s = proof["summary"]
    v = result["versions"]
    lines = [
        "# mergeproof verification report",
        "",
        f"Verdict: **{'OK' if result['verdict']['ok'] else 'FALLS SHORT'}**",
        "",
        f"z3 {v['z3']} · SUMO {v['sumo']} · Python {v['python']}",
        "",
        "## Timings (s)",
        "",
        "Each time is that of the run that computed the unit (`replay_s`: the sum over the replays); "
        "a unit taken from `check`'s content cache keeps it (stderr names the cached units).",
        "",
        *[f"- {k}: {t}" for k, t in result["timings"].items()],
        "",
        "## Domain of every proof",
        "",
        *[f"- `{k}`: {val}" for k, val in proof["domain"].items()],
        "",
        f"## `{me}`: {s['proved']} proved, {s['counterexample']} counterexample, {s['unknown']} unknown",
        "",
        *_matrix(proof),
        "",
        *_shield(proof),
        *_merge_proved(proof),
        *_lemmas(proof),
    ]
    cov = [e for e in proof["obligations"] if e["id"] in ("coverage", "vacuity")]
    lines += ["### coverage and vacuity", "", "| obligation | case | status |", "|---|---|---|"]
    lines += [f"| {e['id']} | {' > '.join(e['path']) or 'all'} | {e['status']} |" for e in cov]
    lines += ["", "## Counterexamples and their SUMO replays", ""]
    for ctl in result["corners"]:
        entries = result["corners"][ctl]["obligations"]
        lines += [f"### `{ctl}`: {len(entries)} counterexamples", ""]
        if not entries:
            continue
        other = "paper" if me == "reference" else "none"
        idx_p, idx_r = _replay_index(result, other), _replay_index(result, me)
        lines += [f"| scenario | obligation | path | margin | replay {other} | replay {me} |",
                  "|---|---|---|---|---|---|"]
        for e in entries:
            name = e["counterexample"]["name"]
            rp, rr = idx_p.get(name, {}), idx_r.get(name, {})
            lines.append(f"| {name} | {e['id']} | {' > '.join(e['path'])} | {e.get('margin')} | "
                         f"{rp.get('verdict', '—')} | {rr.get('verdict', '—')} |")
        lines.append("")
    lines += [f"## Witness states (vacuity) replayed with `{me}`", "",
              "| scenario | path in SUMO | verdict | min gap |", "|---|---|---|---|"]
    for r in result["replays"].get("witnesses", {}).get(me, []):
        mg = r.get("min_gap") or {}
        path = " > ".join(r["path"])
        lines.append(f"| {r['scenario']} | {path} | {r['verdict']} | {mg.get('value')} |")
    lines += ["", "## Regression corpus", "",
              "| scenario | controller | path | verdict | expected | min gap |", "|---|---|---|---|---|---|"]
    for ctl, rs in result["replays"]["corpus"].items():
        for r in rs:
            mg = r.get("min_gap") or {}
            lines.append(f"| {r['scenario']} | {ctl} | {' > '.join(r['path'])} | {r['verdict']} | "
                         f"{r.get('expect') or '—'} | {mg.get('value')} |")
    ag = result.get("agreement")
    if ag:
        lines += ["", "## Does SUMO take the decision the proofs are about?", "",
                  f"`plan()` over floats against exact rationals on {ag['in_domain']} seeded random whole "
                  f"states of the domain (up to 10 vehicles per lane): {ag['disagree']} disagree "
                  f"({100 * ag['disagreement_rate']:.3f}%), {ag['unsafe']} in the unsafe direction, "
                  f"{ag['undecided']} undecided. `reference` cooperates in "
                  f"{100 * ag['cooperation_rate']:.1f}% of them (exactly)."]
    lines += ["", "## Shortfalls", ""] + ([f"- {x}" for x in result["verdict"]["shortfalls"]] or ["none"])
    v = result["verdict"]
    if "corner_states" in v:
        whose = "`paper`" if me == "reference" else f"`{me}`"
        lines += ["", f"`{me}` replayed on the {v['corner_states']} corner states of {whose}: "
                  f"{v[pre + 'no_merge_on_corner_states']} end in `no_merge` (it fell back and R was "
                  "still waiting at the horizon) — not unsafe, but not a merge either."]
    if v.get(pre + "violations_none_has_too"):
        lines += ["", f"Gap violations and contacts in `{me}` replays that the same state also has "
                  "without control (`none`, the same pairs; not counted as shortfalls): "
                  + ", ".join(f"`{s}`" for s in v[pre + "violations_none_has_too"]) + "."]
    if "decisions" in v:
        lines += ["", f"Decisions the replays handed a controller: {v['decisions']}; outside the domain "
                  f"(`strategies.domain.in_domain`): {v['decisions_outside_domain']} (mostly R waiting at "
                  "low speed or close to the lane's end, or mainline vehicles outside the domain's ranges: "
                  "the domain does not reach them yet)."]
    return "\n".join(lines) + "\n"


def why_safe(entry: dict, replay: dict) -> str:
    """Why a confirmed counterexample of ``paper`` can replay ``safe`` in SUMO."""
    ob, path = entry["id"], list(entry["path"])
    if replay["path"] != path:
        if not entry.get("p_selected", True):
            return ("§3.2.1 hands this state to another p, so SUMO's run takes that p's path: for "
                    "this obligation and path no violating state was found where it picks the shape's p")
        if ob == "defined":
            return ("`defined` fails where a printed formula has no solution (e.g. an empty interval); "
                    "the exact run stops there, the float run in SUMO goes on into another case")
        return ("SUMO's run took another path: the state SUMO reports back is the file's up to "
                "rounding, and the decision flips at a guard's boundary")
    if ob in ("actuation", "speed", "defined", "lane.end"):
        return (f"`{ob}` is a limit, not a contact: SUMO executes the commanded motion exactly "
                "(speed mode 32), so the broken limit shows in the proof, not as a collision")
    return ("the continuous-time gap violation falls between SUMO's 0.1 s steps or is smaller than "
            "the replay's resolution (closest sampled gap stays >= S_safe; see each file's margin)")


def corners_paper(result: dict) -> str:
    entries = result["corners"]["paper"]["obligations"]
    idx = _replay_index(result, "paper")
    idx_r = _replay_index(result, "reference")
    lines = ["# Where the printed equations fail (`paper` controller)", "",
             "Every counterexample below was found by z3 over the domain of `reports/verification.md`, "
             "re-checked by exact rational evaluation of the controller's own code, written as a "
             "scenario under `reports/corners/paper/`, and replayed in SUMO with `paper` and "
             "`reference`.", ""]
    by_key: dict[tuple[str, tuple[str, ...]], list[dict]] = {}
    for e in entries:
        by_key.setdefault((e["id"], tuple(e["path"])), []).append(e)
    lines += ["| obligation | path | found | smallest counterexample | paper in SUMO | reference in SUMO |",
              "|---|---|---|---|---|---|"]
    for (ob, path), es in sorted(by_key.items(), key=lambda kv: (kv[0][1], kv[0][0])):
        small = min(es, key=lambda e: len(e["counterexample"]["vehicles"]))
        name = small["counterexample"]["name"]
        rp, rr = idx.get(name, {}), idx_r.get(name, {})
        mg = (rp.get("min_gap") or {}).get("value")
        lines.append(f"| {ob} | {' > '.join(path)} | {len(es)} | `{name}` | {rp.get('verdict', '—')} "
                     f"(min gap {mg}) | {rr.get('verdict', '—')} |")
    reasons: dict[str, int] = {}
    replayed = 0
    for e in entries:
        r = idx.get(e["counterexample"]["name"])
        if r is None:
            continue
        replayed += 1
        if r["verdict"] == "safe":
            why = why_safe(e, r)
            reasons[why] = reasons.get(why, 0) + 1
    lines += ["", "## Where SUMO shows `paper` safe", "",
              f"{sum(reasons.values())} of {replayed} counterexamples replay `safe` with `paper`. Each is a "
              "real violation of the printed equations (re-checked exactly); the replay differs because:", ""]
    lines += [f"- {n} × {why}" for why, n in sorted(reasons.items(), key=lambda kv: -kv[1])] or ["- none"]
    lines += ["", "## Details", ""]
    for (ob, path), es in sorted(by_key.items(), key=lambda kv: (kv[0][1], kv[0][0])):
        small = min(es, key=lambda e: len(e["counterexample"]["vehicles"]))
        c = small["counterexample"]
        lines += [f"### {ob} on {' > '.join(path)}", "", c["description"], ""]
        lines += ["| id | type | lane | x (m) | v (m/s) |", "|---|---|---|---|---|"]
        lines += [f"| {v['id']} | {v['type']} | {v['lane']} | {v['x']} | {v['v']} |" for v in c["vehicles"]]
        r = idx.get(c["name"])
        if r:
            lines += ["", f"SUMO with `paper`: **{r['verdict']}**, path {r['path']}, "
                          f"collisions {len(r['collisions'])}, gap violations {len(r['gap_violations'])}, "
                          f"plan divergence {r['plan_divergence_m']} m."]
            if r["verdict"] == "safe":
                lines += ["", f"Why SUMO shows no harm: {why_safe(small, r)}."]
        lines.append("")
    return "\n".join(lines) + "\n"
