"""The soak's constant-memory latency distribution against exact nearest-rank quantiles."""

from __future__ import annotations

import math
import random

import pytest

from rovapp.demo.trace import LatencyHistogram


def _nearest_rank(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return ordered[max(1, math.ceil(q * len(ordered))) - 1]


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_quantiles_within_the_bin_resolution_of_exact(seed: int) -> None:
    rng = random.Random(seed)
    # Control-cycle-like times: a lognormal body around 150 µs with a few slow outliers.
    values = [rng.lognormvariate(math.log(150e-6), 0.5) for _ in range(20_000)]
    values += [rng.uniform(5e-3, 80e-3) for _ in range(40)]
    hist = LatencyHistogram(lo=1e-7, hi=10.0, resolution=0.01)
    for v in values:
        hist.add(v)
    assert hist.count == len(values)
    assert hist.min == min(values)
    assert hist.max == max(values)
    assert hist.mean == pytest.approx(sum(values) / len(values))
    for q in (0.0, 0.01, 0.5, 0.9, 0.95, 0.99, 0.999, 1.0):
        exact = _nearest_rank(values, q)
        got = hist.quantile(q)
        # The upper edge of the bin holding the rank: never below it (bar float rounding at a
        # bin edge), at most one bin width above it.
        assert exact * (1 - 1e-9) <= got <= exact * 1.01 * (1 + 1e-9), (q, exact, got)


def test_memory_does_not_depend_on_the_number_of_values() -> None:
    hist = LatencyHistogram(lo=1e-6, hi=1.0, resolution=0.05)
    bins = len(hist._counts)
    for i in range(100_000):
        hist.add(1e-6 * (1 + i % 5000))
    assert len(hist._counts) == bins
    # ln(1e6) / ln(1.05) regular bins, plus one below lo and one above hi.
    assert bins == math.ceil(math.log(1e6) / math.log1p(0.05)) + 2


def test_out_of_range_values_are_counted_and_clipped_to_the_exact_extremes() -> None:
    hist = LatencyHistogram(lo=1e-3, hi=1.0, resolution=0.1)
    for v in (0.0, 5e-4, 2.0, 30.0, math.nan):
        hist.add(v)
    assert hist.count == 4  # NaN has no rank
    assert hist.quantile(0.0) == 0.0
    assert hist.quantile(0.5) == 1e-3  # the below-range bin's upper edge is lo
    assert hist.quantile(0.75) == 30.0  # the above-range bin reports the exact max
    assert hist.quantile(1.0) == 30.0


def test_empty_and_bad_arguments() -> None:
    hist = LatencyHistogram()
    assert math.isnan(hist.quantile(0.5))
    assert math.isnan(hist.mean)
    with pytest.raises(ValueError, match="within"):
        hist.quantile(1.5)
    with pytest.raises(ValueError, match="lo < hi"):
        LatencyHistogram(lo=1.0, hi=0.5)
    with pytest.raises(ValueError, match="resolution"):
        LatencyHistogram(resolution=0.0)
