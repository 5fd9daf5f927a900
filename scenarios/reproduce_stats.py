"""Statistics of the reproduction (pure): Eq (36) improvement rates in two readings and
their 95 % intervals.

Eq (36) compares a measure m under no control (m_nc) and preemptive control (m_pc):
I = (1 − m_pc / m_nc) × 100 where lower is better (delays, fuel), (m_pc / m_nc − 1) × 100
where higher is better (speeds, throughput).  Over K seeds (both strategies of one seed
see the same demand, so the seeds are K pairs) it can be read two ways:

* **per-seed mean**: Eq (36) per seed, averaged over the K seeds; ``ci95`` is the
  Student-t interval of those K rates (``ci95``);
* **ratio of means**: Eq (36) on mean(m_pc) / mean(m_nc); ``fieller95`` is Fieller's 95 %
  interval of that ratio over the K pairs (it uses the pairs' covariance, is exact for
  normal pairs, needs no resampling and so is deterministic).  It is bounded only when
  mean(m_nc) is significantly non-zero (a > 0 below); otherwise it is reported as null.

The per-seed mean weighs a seed whose baseline broke down (a large m_nc) like any other;
the ratio of means weighs each seed by its m_nc.  They differ most where the seeds differ.
"""

from __future__ import annotations

import math
from typing import Any

T975 = (12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179, 2.160, 2.145,
        2.131, 2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064, 2.060, 2.056, 2.052, 2.048,
        2.045, 2.042)


def t975(df: int) -> float:
    """Two-sided 95 % Student t quantile t_{0.975, df} (normal beyond df = 30)."""
    return T975[df - 1] if 1 <= df <= len(T975) else 1.960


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
    t = t975(n - 1)
    return [m - t * s / math.sqrt(n), m + t * s / math.sqrt(n)]


def _pairs(nc: list[float], pc: list[float]) -> list[tuple[float, float]]:
    return [(a, b) for a, b in zip(nc, pc, strict=True) if math.isfinite(a) and math.isfinite(b)]


def fieller95(nc: list[float], pc: list[float]) -> list[float] | None:
    """Fieller's 95 % interval of R = mean(pc) / mean(nc) over the finite pairs.

    With x = nc, y = pc, K pairs, sample (co)variances s_xx, s_yy, s_xy and t = t_{0.975,K−1},
    the interval is {R : (ȳ − R x̄)² ≤ t² (s_yy − 2 R s_xy + R² s_xx) / K}, the roots of
    a R² + b R + c = 0 with a = x̄² − t² s_xx / K, b = −2 (x̄ ȳ − t² s_xy / K),
    c = ȳ² − t² s_yy / K.  None for K < 2 or when it is unbounded (a ≤ 0)."""
    ps = _pairs(nc, pc)
    k = len(ps)
    if k < 2:
        return None
    xb = sum(a for a, _ in ps) / k
    yb = sum(b for _, b in ps) / k
    sxx = sum((a - xb) ** 2 for a, _ in ps) / (k - 1)
    syy = sum((b - yb) ** 2 for _, b in ps) / (k - 1)
    sxy = sum((a - xb) * (b - yb) for a, b in ps) / (k - 1)
    q = t975(k - 1) ** 2 / k
    a = xb * xb - q * sxx
    b = -2.0 * (xb * yb - q * sxy)
    c = yb * yb - q * syy
    disc = b * b - 4.0 * a * c
    if a <= 0.0 or disc < 0.0:
        return None
    r = math.sqrt(disc)
    return [(-b - r) / (2.0 * a), (-b + r) / (2.0 * a)]


def ratio_improvement(nc: list[float], pc: list[float], higher_is_better: bool = False) -> float:
    """Eq (36) on the ratio of the means over the finite pairs."""
    ps = _pairs(nc, pc)
    if not ps:
        return math.nan
    return improvement(sum(a for a, _ in ps) / len(ps), sum(b for _, b in ps) / len(ps), higher_is_better)


def ratio_ci95(nc: list[float], pc: list[float], higher_is_better: bool = False) -> list[float] | None:
    """Fieller's interval of R mapped through Eq (36): [(1 − hi)·100, (1 − lo)·100] for
    lower-is-better measures, [(lo − 1)·100, (hi − 1)·100] for higher-is-better ones."""
    f = fieller95(nc, pc)
    if f is None:
        return None
    lo, hi = f
    return [(lo - 1.0) * 100.0, (hi - 1.0) * 100.0] if higher_is_better else \
        [(1.0 - hi) * 100.0, (1.0 - lo) * 100.0]


def _r(x: float | None, nd: int) -> float | None:
    return None if x is None or not math.isfinite(x) else round(x, nd)


def both_readings(nc: list[float], pc: list[float], higher_is_better: bool = False,
                  nd: int = 2) -> dict[str, Any]:
    """Eq (36) both ways over K paired seeds: ``per_seed_mean`` with its t-interval
    ``per_seed_ci95``, ``ratio_of_means`` with Fieller's ``ratio_ci95`` (rounded to ``nd``)."""
    per = [improvement(a, b, higher_is_better) for a, b in zip(nc, pc, strict=True)]
    ci = ci95(per)
    rci = ratio_ci95(nc, pc, higher_is_better)
    return {"per_seed_mean": _r(mean(per), nd),
            "per_seed_ci95": None if ci is None else [_r(ci[0], nd), _r(ci[1], nd)],
            "ratio_of_means": _r(ratio_improvement(nc, pc, higher_is_better), nd),
            "ratio_ci95": None if rci is None else [_r(rci[0], nd), _r(rci[1], nd)]}


def sum_counts(counts: Any) -> dict[str, int]:
    out: dict[str, int] = {}
    for c in counts:
        for k, v in c.items():
            out[k] = out.get(k, 0) + v
    return dict(sorted(out.items(), key=lambda kv: (-kv[1], kv[0])))
