"""What a replay measures at every step: same-lane gaps, S_safe violations, collisions,
hard braking, the planned vehicles' divergence from their plan, R's merge."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from mergeproof.scenarios.network import Geometry
from mergeproof.scenarios.replay_sumo import LANE, POS, SPEED, Results
from mergeproof.scenarios.replay_tracks import Track

#: Per logical lane (ramp, outer, inner): (x, id) of every vehicle in it, sorted by x
#: once ``Metrics.measure`` has seen two or more vehicles in the lane.
Rows = tuple[list[tuple[float, str]], ...]


def rounded(x: float | None) -> float | None:
    """A measurement as written to a result: 4 decimals, so the bytes are reproducible."""
    # "+ 0.0" turns -0.0 into 0.0.
    return None if x is None else round(float(x), 4) + 0.0


@dataclass
class Metrics:
    """Everything measured during one run, updated once per step.

    The step work is the replay's overhead over bare SUMO stepping, so it works on
    plain dicts and tuples: lane id -> (logical lane, x offset) is precomputed, the
    acceleration is the speed change over the step (exact under the ballistic update,
    and it also shows the instant stop at the acceleration lane's dead end, for which
    SUMO reports no acceleration).
    """

    s_safe: float
    dt: float
    lane_map: dict[str, tuple[int, float]]
    lengths: dict[str, float]
    brake_dv: dict[str, float]  # speed change per step beyond the comfort decel
    target: str
    rows: Rows = ((), (), ())  # type: ignore[assignment]
    prev_v: dict[str, float] = field(default_factory=dict)
    min_gap: tuple[float, float, str, str] | None = None
    open_viol: dict[tuple[str, str], list[Any]] = field(default_factory=dict)
    violations: list[dict[str, Any]] = field(default_factory=list)
    collisions: list[dict[str, Any]] = field(default_factory=list)
    seen_collisions: set[frozenset[str]] = field(default_factory=set)
    braking: dict[str, list[float]] = field(default_factory=dict)
    divergence: float = 0.0
    lane_failures: set[str] = field(default_factory=set)
    merge: tuple[float, float] | None = None
    # For the text report only (not SPEC §5): where each collision and each violation
    # episode began, (lane index or SUMO lane id, x); who and when the largest divergence;
    # when each lane failure was first seen.
    places: dict[tuple[str, str, float | None], tuple[int | str, float | None]] = field(default_factory=dict)
    divergence_at: tuple[str, float] | None = None
    lane_failed_at: dict[str, float] = field(default_factory=dict)

    def measure(self, k: int, t: float, res: Results, tracks: dict[str, Track]) -> None:
        """Take step ``k`` (time ``t``) of the results ``res`` under the plan ``tracks``."""
        # One pass, locals and literal keys: this loop is most of the replay's
        # per-step cost over bare SUMO stepping.
        lane_map, brake_dv, prev_v = self.lane_map, self.brake_dv, self.prev_v
        LANE_, POS_, SPEED_ = LANE, POS, SPEED  # noqa: N806
        rows: Rows = ([], [], [])
        div = self.divergence
        for vid, r in res.items():
            li, off = lane_map[r[LANE_]]
            x = r[POS_] + off
            rows[li].append((x, vid))
            v = r[SPEED_]
            pv = prev_v.get(vid)
            if pv is not None and v - pv < brake_dv[vid]:
                self._brake(vid, t, (pv - v) / self.dt)
            prev_v[vid] = v
            tr = tracks.get(vid)
            if tr is not None:
                d = x - tr.px[k - tr.k0]
                if d > div or -d > div:
                    div = abs(d)
                    self.divergence_at = (vid, t)
                # At the decision instant itself a lane change cannot have happened yet.
                if li != (tr.li_to if k >= tr.k_switch else tr.li_from) and k > tr.k0:
                    self.lane_failures.add(vid)
                    self.lane_failed_at.setdefault(vid, t)
        self.divergence = div
        if self.merge is None:
            r = res.get(self.target)
            if r is not None:
                li, off = lane_map[r[LANE_]]
                if li == 1:
                    self.merge = (t, r[POS_] + off)
        self._gaps(t, rows)
        self.rows = rows

    def _brake(self, vid: str, t: float, decel: float) -> None:
        b = self.braking.get(vid)
        if b is None:
            self.braking[vid] = [t, decel]
        elif decel > b[1]:
            b[1] = decel

    def _gaps(self, t: float, rows: Rows) -> None:
        lengths, s_safe = self.lengths, self.s_safe
        best = self.min_gap[0] if self.min_gap is not None else float("inf")
        now: list[tuple[str, str]] = []
        for li, row in enumerate(rows):
            if len(row) < 2:
                continue
            row.sort()
            xf, f = row[0]
            for xl, lead in row[1:]:
                gap = xl - lengths[lead] - xf
                if gap < best:
                    best = gap
                    self.min_gap = (gap, t, lead, f)
                if gap < s_safe:
                    key = (lead, f)
                    now.append(key)
                    ep = self.open_viol.get(key)
                    if ep is None:
                        self.open_viol[key] = [t, gap, t]
                        self.places[(lead, f, rounded(t))] = (li, xf)
                    elif gap < ep[1]:
                        ep[1], ep[2] = gap, t
                xf, f = xl, lead
        if len(self.open_viol) > len(now):
            for key in [k for k in self.open_viol if k not in now]:
                self._close(key)

    def collide(self, t: float, collisions: Any, geo: Geometry) -> None:
        """Register SUMO's collisions of this step, each pair once per run."""
        for c in collisions:
            key = frozenset((c.collider, c.victim))
            if key not in self.seen_collisions:
                self.seen_collisions.add(key)
                lane, x = geo.from_sumo(c.lane, c.pos) if c.lane in self.lane_map else (c.lane, None)
                self.places[(c.collider, c.victim, None)] = (lane, x)
                row = {"time": rounded(t), "collider": c.collider, "victim": c.victim, "lane": lane}
                self.collisions.append(row)

    def _close(self, key: tuple[str, str]) -> None:
        t0, gmin, tmin = self.open_viol.pop(key)
        self.violations.append(
            {"time": rounded(t0), "leader": key[0], "follower": key[1], "gap": rounded(gmin),
             "min_time": rounded(tmin)}
        )

    def finish(self) -> None:
        """Close the violation episodes still open at the horizon; order them."""
        for key in sorted(self.open_viol):
            self._close(key)
        self.violations.sort(key=lambda v: (v["time"], v["leader"], v["follower"]))
