"""Statistics of many runs (pure functions, numpy and math only): a sample's mean, standard deviation, confidence
interval of the mean from Student's t-distribution and percentiles (``describe``), and a rate with its Wilson score
interval (``wilson_interval``).

The t quantile is computed here (no statistics package is a dependency): Student's t CDF through the regularized
incomplete beta function (continued fraction, modified Lentz), inverted by bisection to well below 1e-9.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from statistics import NormalDist
from typing import Any

import numpy as np

__all__ = ["PERCENTILES", "describe", "t_cdf", "t_quantile", "wilson_interval"]

PERCENTILES = (5, 25, 50, 75, 95)
CONFIDENCE = 0.95
_BETA_CF_TERMS = 300  # continued-fraction terms; converges in far fewer for the t CDF's arguments
_BETA_CF_EPS = 1e-15
_BISECTION_STEPS = 200


def _beta_continued_fraction(a: float, b: float, x: float) -> float:
    """The continued fraction of the incomplete beta function (Numerical Recipes' betacf, modified Lentz)."""
    tiny = 1e-300
    qab, qap, qam = a + b, a + 1.0, a - 1.0
    c, d = 1.0, 1.0 - qab * x / qap
    d = 1.0 / (d if abs(d) > tiny else tiny)
    h = d
    for m in range(1, _BETA_CF_TERMS + 1):
        m2 = 2 * m
        for num in (m * (b - m) * x / ((qam + m2) * (a + m2)), -(a + m) * (qab + m) * x / ((a + m2) * (qap + m2))):
            d = 1.0 + num * d
            d = 1.0 / (d if abs(d) > tiny else tiny)
            c = 1.0 + num / c
            c = c if abs(c) > tiny else tiny
            h *= d * c
        if abs(d * c - 1.0) < _BETA_CF_EPS:
            break
    return h


def _regularized_beta(a: float, b: float, x: float) -> float:
    """I_x(a, b) for a, b > 0 and 0 <= x <= 1."""
    if x <= 0.0:
        return 0.0
    if x >= 1.0:
        return 1.0
    log_front = math.lgamma(a + b) - math.lgamma(a) - math.lgamma(b) + a * math.log(x) + b * math.log1p(-x)
    if x < (a + 1.0) / (a + b + 2.0):
        return math.exp(log_front) * _beta_continued_fraction(a, b, x) / a
    return 1.0 - math.exp(log_front) * _beta_continued_fraction(b, a, 1.0 - x) / b


def t_cdf(t: float, df: float) -> float:
    """P(T <= t) for Student's t-distribution with ``df`` > 0 degrees of freedom."""
    if not df > 0:
        raise ValueError(f"degrees of freedom must be > 0, got {df!r}")
    tail = 0.5 * _regularized_beta(df / 2.0, 0.5, df / (df + t * t))
    return 1.0 - tail if t >= 0 else tail


def t_quantile(p: float, df: float) -> float:
    """The t with P(T <= t) = p, for 0 < p < 1 and ``df`` > 0 (e.g. t_quantile(0.975, 10) = 2.2281...)."""
    if not 0.0 < p < 1.0:
        raise ValueError(f"probability must be in (0, 1), got {p!r}")
    if p < 0.5:
        return -t_quantile(1.0 - p, df)
    lo, hi = 0.0, 1.0
    for _ in range(_BISECTION_STEPS):  # bracket: the quantile of df = 1 near p = 1 - 1e-12 is about 3e11
        if t_cdf(hi, df) >= p:
            break
        lo, hi = hi, hi * 2.0
    for _ in range(_BISECTION_STEPS):
        mid = 0.5 * (lo + hi)
        if t_cdf(mid, df) < p:
            lo = mid
        else:
            hi = mid
        if hi - lo <= 1e-12 * max(1.0, hi):
            break
    return 0.5 * (lo + hi)


def _z(confidence: float) -> float:
    """The standard normal quantile of (1 + confidence) / 2."""
    return NormalDist().inv_cdf(0.5 + confidence / 2.0)


def wilson_interval(successes: int, trials: int, confidence: float = CONFIDENCE) -> tuple[float, float]:
    """The Wilson score interval of a rate ``successes`` / ``trials`` (trials >= 1): exact at 0 and at trials, never
    outside [0, 1], unlike the normal approximation. Raises ValueError for counts out of range."""
    if trials < 1 or not 0 <= successes <= trials:
        raise ValueError(f"need 0 <= successes <= trials and trials >= 1, got {successes} of {trials}")
    z = _z(confidence)
    n = float(trials)
    phat = successes / n
    denom = 1.0 + z * z / n
    centre = (phat + z * z / (2.0 * n)) / denom
    half = z * math.sqrt(phat * (1.0 - phat) / n + z * z / (4.0 * n * n)) / denom
    low = 0.0 if successes == 0 else max(0.0, centre - half)
    high = 1.0 if successes == trials else min(1.0, centre + half)
    return low, high


def describe(values: Sequence[float | None], confidence: float = CONFIDENCE) -> dict[str, Any]:
    """Summary of a sample (None and NaN left out, and counted): n, missing, mean, std (n - 1), the confidence
    interval of the mean ``ci`` = mean -/+ t_{(1+c)/2, n-1} std / sqrt(n) (None below two values), min, max and the
    PERCENTILES as p5 ... p95 (linear interpolation). Every figure is None for an empty sample."""
    raw = [v for v in values if v is not None]
    data = np.array([v for v in raw if math.isfinite(v)], dtype=float)
    out: dict[str, Any] = {"n": int(data.size), "missing": len(values) - int(data.size)}
    if data.size == 0:
        out.update(mean=None, std=None, ci=None, min=None, max=None, **{f"p{q}": None for q in PERCENTILES})
        return out
    mean = float(np.mean(data))
    std = float(np.std(data, ddof=1)) if data.size > 1 else None
    ci = None
    if std is not None:
        half = t_quantile(0.5 + confidence / 2.0, data.size - 1) * std / math.sqrt(data.size)
        ci = [mean - half, mean + half]
    out.update(mean=mean, std=std, ci=ci, min=float(np.min(data)), max=float(np.max(data)))
    for q, v in zip(PERCENTILES, np.percentile(data, PERCENTILES), strict=True):
        out[f"p{q}"] = float(v)
    return out
