"""Surrogate safety measures from SUMO's ssm device (SUMO-NOTES: "Surrogate safety
measures"): the options that equip every vehicle, and the conflicts of the output file.

Every vehicle carries the device (``--device.ssm.probability 1``, deterministic, so no
random number is drawn and the run is unchanged) and logs time-to-collision only, with
the threshold ``TTC_MAX`` = 1.5 s: SUMO writes a ``<conflict>`` for every encounter whose
TTC fell below it, with its ``<minTTC time value type>``.  The detection range is SUMO's
default 50 m: a TTC below 1.5 s needs a gap below 1.5 s × v_max = 41.7 m, 48.7 m front to
front with the 7 m truck.  The device sees only same-lane and junction-merging pairs (not
neighbouring lanes), so a merge shows up as the following pair it creates.

With every vehicle equipped, one conflict is logged twice (ego and foe swapped, same minTTC
time and value): ``conflicts`` counts each unordered pair once per minTTC instant, and only
if that instant lies in the measured window.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

TTC_MAX = 1.5  # s: conflicts with minTTC below this are counted
RANGE = 50.0  # m: SUMO's default detection range (see the module docstring)
# SUMO's encounter types (MSDevice_SSM::EncounterType) of the minTTC instant, grouped.
FOLLOWING_TYPES = frozenset({1, 2, 3})
MERGING_TYPES = frozenset({5, 6, 7, 8})


def ssm_options(path: Path) -> list[str]:
    """SUMO options that equip every vehicle with the ssm device writing to ``path``."""
    return ["--device.ssm.probability", "1", "--device.ssm.deterministic", "true",
            "--device.ssm.measures", "TTC", "--device.ssm.thresholds", repr(TTC_MAX),
            "--device.ssm.range", repr(RANGE), "--device.ssm.file", str(path)]


def conflicts(path: Path, begin: float, end: float, controlled: set[str]) -> dict[str, Any]:
    """The TTC conflicts of the ssm output at ``path`` with minTTC < ``TTC_MAX`` at an instant
    in [begin, end): how many, how many involve a ``controlled`` vehicle, by encounter type,
    and the smallest minTTC (null for none)."""
    seen: dict[tuple[str, str, float], tuple[float, int]] = {}
    if path.is_file():
        for el in ET.parse(path).getroot().iter("conflict"):
            ttc = el.find("minTTC")
            if ttc is None or ttc.get("value", "NA") == "NA":
                continue
            value, t = float(ttc.get("value", "nan")), float(ttc.get("time", "nan"))
            if not (math.isfinite(value) and value < TTC_MAX and begin <= t < end):
                continue
            a, b = sorted((el.get("ego", ""), el.get("foe", "")))
            seen.setdefault((a, b, t), (value, int(float(ttc.get("type", "-1")))))
    n_ctl = sum(1 for (a, b, _) in seen if a in controlled or b in controlled)
    types = [ty for _, ty in seen.values()]
    return {"conflicts": len(seen), "controlled": n_ctl, "other": len(seen) - n_ctl,
            "following": sum(1 for ty in types if ty in FOLLOWING_TYPES),
            "merging": sum(1 for ty in types if ty in MERGING_TYPES),
            "min_ttc": min((v for v, _ in seen.values()), default=None)}
