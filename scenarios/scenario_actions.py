"""SPEC §4 ``actions``: the script of a vehicle outside every plan (how a counterexample
of the ``braking`` traffic model, SPEC §7, is written down).

An action either holds an acceleration for a while (``accel`` m/s² for ``for`` s, from
``t``) or changes lanes at ``t`` (``lane``, the adjacent mainline lane).
"""

from __future__ import annotations

from dataclasses import dataclass
from fractions import Fraction
from typing import Any

from mergeproof.scenarios.scenario_check import Checker, fmt, type_name
from mergeproof.strategies.params import Params

ACTION_KEYS = ("t", "accel", "for", "lane")
MAINLINE = ("outer", "inner")


@dataclass(frozen=True)
class Action:
    """From ``t`` (s) hold ``accel`` for ``duration`` s (the file's key ``for``), or at
    ``t`` change to ``lane``: exactly one of the two kinds is set."""

    t: float
    accel: float | None = None
    duration: float | None = None
    lane: str | None = None

    @property
    def end(self) -> float:
        """When an acceleration window ends (its start for a lane change)."""
        return self.t + (self.duration or 0.0)

    def to_json(self) -> dict[str, Any]:
        """The action as written to a file, SPEC key order."""
        if self.lane is not None:
            return {"t": float(self.t), "lane": self.lane}
        return {"t": float(self.t), "accel": float(self.accel or 0.0), "for": float(self.duration or 0.0)}


def _exact(x: float) -> Fraction:
    # The decimal the file wrote: 0.1 + 0.2 must end exactly where 0.3 begins.
    return Fraction(repr(float(x)))


def parse_actions(
    chk: Checker, raw: object, here: str, vtype: str, lane: str, world: Params, horizon: float
) -> tuple[Action, ...]:
    """Validate one vehicle's ``actions`` (``here`` names the vehicle in errors): known
    keys, ``t`` in [0, horizon) and sorted, accelerations within the type's
    [−decel, accel] for ``for`` > 0 s inside the horizon, windows not overlapping,
    lane changes to the adjacent mainline lane (CAVs only on the inner lane)."""
    where = f"{here}.actions"
    if not isinstance(raw, list):
        raise chk.fail(where, f"must be a list, not {type_name(raw)}")
    out: list[Action] = []
    lane_now = lane  # the lane the script has the vehicle in
    prev_t: float | None = None
    window: tuple[Fraction, int] | None = None  # end and index of the last acceleration window
    for j, item in enumerate(raw):
        at = f"{where}[{j}]"
        if not isinstance(item, dict):
            raise chk.fail(at, f"must be an object, not {type_name(item)}")
        chk.keys(item, ACTION_KEYS, f"{at}.")
        if "t" not in item:
            raise chk.fail(f"{at}.t", "missing required field")
        t = chk.number(item["t"], f"{at}.t")
        if not 0 <= t < horizon:
            raise chk.fail(f"{at}.t", f"must be >= 0 and < horizon = {fmt(horizon)} s, not {fmt(t)}")
        if prev_t is not None and t < prev_t:
            raise chk.fail(f"{at}.t", f"actions must be sorted by t: {fmt(t)} comes after t = {fmt(prev_t)}")
        prev_t = t
        is_lane, is_accel = "lane" in item, "accel" in item or "for" in item
        if is_lane and is_accel:
            raise chk.fail(at, "an action has either accel and for, or lane, not both")
        if is_lane:
            lane_now = _lane_action(chk, item["lane"], f"{at}.lane", vtype, lane_now, t)
            out.append(Action(t, lane=lane_now))
            continue
        if not is_accel:
            raise chk.fail(at, "needs accel and for (an acceleration window) or lane (a lane change)")
        for key in ("accel", "for"):
            if key not in item:
                rule = "missing required field (an acceleration window has accel and for)"
                raise chk.fail(f"{at}.{key}", rule)
        a = chk.number(item["accel"], f"{at}.accel")
        vt = world.types[vtype]
        lo, hi = -float(vt.decel), float(vt.accel)
        if not lo <= a <= hi:
            raise chk.fail(
                f"{at}.accel",
                f"must be in [-decel, accel] = [{fmt(lo)}, {fmt(hi)}] m/s² of a {vtype} (Table 1), "
                f"not {fmt(a)}",
            )
        d = chk.number(item["for"], f"{at}.for")
        if d <= 0:
            raise chk.fail(f"{at}.for", f"must be > 0 s, not {fmt(d)}")
        end = _exact(t) + _exact(d)
        if end > _exact(horizon):
            raise chk.fail(
                f"{at}.for",
                f"runs past the horizon: t + for = {fmt(float(end))} s > horizon = {fmt(horizon)} s",
            )
        if window is not None and _exact(t) < window[0]:
            raise chk.fail(
                f"{at}.t",
                f"acceleration windows overlap: starts at {fmt(t)} s, before actions[{window[1]}] "
                f"ends at {fmt(float(window[0]))} s",
            )
        window = (end, j)
        out.append(Action(t, accel=a, duration=d))
    return tuple(out)


def _lane_action(chk: Checker, value: object, where: str, vtype: str, lane_now: str, t: float) -> str:
    """The lane a lane action at ``t`` goes to, from ``lane_now``: the other mainline lane."""
    to = chk.choice(value, MAINLINE, where)
    if lane_now not in MAINLINE:
        rule = f"a lane action changes between outer and inner only; the vehicle is in {lane_now}"
        raise chk.fail(where, rule)
    if to == lane_now:
        other = MAINLINE[1 - MAINLINE.index(lane_now)]
        raise chk.fail(
            where,
            f"must be the adjacent lane: the vehicle is in {lane_now} at t = {fmt(t)} s, "
            f"so lane must be {other}",
        )
    if vtype == "CAT" and to == "inner":
        raise chk.fail(where, "a CAT may not use the inner lane (CAVs only, SPEC §3.3)")
    return to
