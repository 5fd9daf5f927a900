"""A finished replay as SPEC §5 ``mergeproof.replay/1``: the verdict and the result."""

from __future__ import annotations

from typing import Any

from mergeproof.scenarios.replay_metrics import Metrics, rounded
from mergeproof.scenarios.scenario import Scenario
from mergeproof.strategies.plan import LANES

FORMAT = "mergeproof.replay/1"
DIVERGENCE_LIMIT = 0.05  # m, SPEC §5 verdict "diverged"


def verdict(m: Metrics) -> str:
    """SPEC §5: contact first, then a plan SUMO did not execute, then gaps, then the merge."""
    if m.collisions:
        return "collision"
    if m.divergence > DIVERGENCE_LIMIT or m.lane_failures:
        return "diverged"
    if m.violations:
        return "gap_violation"
    if m.merge is None:
        return "no_merge"
    return "safe"


def result(
    scn: Scenario, controller: str, path: list[str], m: Metrics,
    decisions: list[dict[str, Any]], shield: list[dict[str, Any]],
) -> dict[str, Any]:
    """The ``mergeproof.replay/1`` object of a finished run (``m.finish()`` called):
    ``decisions`` every decision the controller took, ``shield`` every intervention of
    the runtime shield (``replay_shield.REASONS``), each in order (SPEC §5)."""
    import libsumo

    if m.min_gap is None:
        min_gap: dict[str, Any] = {"value": None, "time": None, "leader": None, "follower": None}
    else:
        g, t, lead, f = m.min_gap
        min_gap = {"value": rounded(g), "time": rounded(t), "leader": lead, "follower": f}
    return {
        "format": FORMAT,
        "scenario": scn.name,
        "controller": controller,
        "sumo": libsumo.getVersion()[1].removeprefix("SUMO ").strip(),
        "path": list(path),
        "verdict": verdict(m),
        "merged": m.merge is not None,
        "merge_time": rounded(m.merge[0]) if m.merge else None,
        "merge_x": rounded(m.merge[1]) if m.merge else None,
        "min_gap": min_gap,
        "collisions": m.collisions,
        "gap_violations": m.violations,
        "emergency_braking": [
            {"time": rounded(tb), "vehicle": vid, "decel": rounded(d)}
            for vid, (tb, d) in sorted(m.braking.items(), key=lambda kv: (kv[1][0], kv[0]))
        ],
        "plan_divergence_m": rounded(m.divergence),
        "decisions": decisions,
        "shield": shield,
    }


def explain(m: Metrics, told: list[dict[str, Any]]) -> dict[str, Any]:
    """What the text report of a replay needs beyond SPEC §5 (``--json`` leaves it out):
    ``decisions`` one entry per SPEC decision (feasible, the cooperative vehicle, the
    planned merge instant, the controller's note); ``collisions`` / ``gap_violations``
    the place (lane, x) of each SPEC entry, in the same order; ``divergence`` who and
    when the largest plan divergence; ``lane_failures`` when each was first seen;
    ``target`` R's last lane, x and speed (None for all three once it has left)."""

    def place(key: tuple[str, str, float | None]) -> dict[str, Any]:
        lane, x = m.places.get(key, (None, None))
        return {"lane": LANES[lane] if isinstance(lane, int) else lane, "x": rounded(x)}

    end: dict[str, Any] = {"lane": None, "x": None, "v": None}
    for li, row in enumerate(m.rows):
        for x, vid in row:
            if vid == m.target:
                end = {"lane": LANES[li], "x": rounded(x), "v": rounded(m.prev_v.get(vid))}
    div = None if m.divergence_at is None else {
        "vehicle": m.divergence_at[0], "time": rounded(m.divergence_at[1]), "value": rounded(m.divergence)}
    return {
        "decisions": told,
        "collisions": [place((c["collider"], c["victim"], None)) for c in m.collisions],
        "gap_violations": [place((v["leader"], v["follower"], v["time"])) for v in m.violations],
        "divergence": div,
        "lane_failures": [{"vehicle": vid, "time": rounded(t)} for vid, t in
                          sorted(m.lane_failed_at.items(), key=lambda kv: (kv[1], kv[0]))],
        "target": end,
    }
