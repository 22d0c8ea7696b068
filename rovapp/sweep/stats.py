"""Interval estimates for the report: Student-t for means, Wilson for success rates."""

from __future__ import annotations

import math
import statistics
from collections.abc import Sequence
from dataclasses import dataclass

__all__ = ["Mean", "Rate", "mean_ci", "wilson"]

_Z95 = 1.959963984540054  # the normal's 97.5 % quantile


@dataclass(frozen=True)
class Mean:
    """A sample mean with its two-sided 95 % Student-t confidence interval (None: n < 2)."""

    n: int
    mean: float | None
    low: float | None
    high: float | None


@dataclass(frozen=True)
class Rate:
    """A proportion with its 95 % Wilson score interval."""

    n: int
    successes: int
    rate: float | None
    low: float | None
    high: float | None


def mean_ci(values: Sequence[float | None], level: float = 0.95) -> Mean:
    """Mean and t interval of the values that are not None (a run without the figure)."""
    from scipy.stats import t

    xs = [float(v) for v in values if v is not None and not math.isnan(float(v))]
    if not xs:
        return Mean(0, None, None, None)
    m = statistics.fmean(xs)
    if len(xs) < 2:
        return Mean(1, m, None, None)
    half = float(t.ppf((1 + level) / 2, len(xs) - 1)) * statistics.stdev(xs) / math.sqrt(len(xs))
    return Mean(len(xs), m, m - half, m + half)


def wilson(successes: int, n: int) -> Rate:
    """Success rate with the Wilson score interval (sound at 0 % and 100 %, unlike Wald's)."""
    if n == 0:
        return Rate(0, 0, None, None, None)
    p = successes / n
    z2 = _Z95**2
    centre = (p + z2 / (2 * n)) / (1 + z2 / n)
    half = _Z95 * math.sqrt(p * (1 - p) / n + z2 / (4 * n * n)) / (1 + z2 / n)
    # exact at the ends: centre - half is 0 (or centre + half 1) but for a rounding error
    low = 0.0 if successes == 0 else max(0.0, centre - half)
    high = 1.0 if successes == n else min(1.0, centre + half)
    return Rate(n, successes, p, low, high)
