"""Statistics of the reproduction (pure): Eq (36) improvement rates and their t-intervals."""

from __future__ import annotations

import math
from typing import Any

T975 = (12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179, 2.160, 2.145,
        2.131, 2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064, 2.060, 2.056, 2.052, 2.048,
        2.045, 2.042)


def improvement(nc: float, pc: float, higher_is_better: bool = False) -> float:
    """Eq (36): (1 − pc / nc) × 100; for speeds (pc / nc − 1) × 100."""
    if not (math.isfinite(nc) and math.isfinite(pc)) or nc == 0:
        return math.nan
    return (pc / nc - 1.0) * 100.0 if higher_is_better else (1.0 - pc / nc) * 100.0


def mean(xs: list[float]) -> float:
    ys = [x for x in xs if math.isfinite(x)]
    return sum(ys) / len(ys) if ys else math.nan


def ci95(xs: list[float]) -> list[float] | None:
    """t-interval of the mean of ``xs`` (finite values only); None for fewer than 2."""
    ys = [x for x in xs if math.isfinite(x)]
    n = len(ys)
    if n < 2:
        return None
    m = sum(ys) / n
    s = math.sqrt(sum((y - m) ** 2 for y in ys) / (n - 1))
    t = T975[n - 2] if n - 1 <= len(T975) else 1.960
    return [m - t * s / math.sqrt(n), m + t * s / math.sqrt(n)]


def sum_counts(counts: Any) -> dict[str, int]:
    out: dict[str, int] = {}
    for c in counts:
        for k, v in c.items():
            out[k] = out.get(k, 0) + v
    return dict(sorted(out.items(), key=lambda kv: (-kv[1], kv[0])))
