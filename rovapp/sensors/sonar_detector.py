"""Wall-return detector for one Ping360 echo profile, and the device's range arithmetic.

Detector, in order (each step's constant is in :class:`DetectorConfig`):

1. **Blanking.** Samples nearer than ``blanking_m`` are ignored: the transducer rings down there.
2. **Noise floor.** The median of the remaining samples, and their spread as 1.4826·MAD; a wall
   echo occupies a handful of samples, so both are robust to it.
3. **Threshold.** ``floor + max(k_sigma · spread, min_excess)``; the second term keeps a very
   quiet profile (spread ≈ 0) from triggering on quantisation noise.
4. **First strong return.** The first sample at or above the threshold, then forward to the
   local maximum of that return (at most ``peak_window`` samples on). The *first* one, because
   a wall's echo comes before its multipath and before what lies behind it.
5. **Sub-bin refinement.** A parabola through the peak sample and its two neighbours gives the
   peak's fractional index (at most ±0.5 sample).

Range of sample ``i`` is ``i · sample_period · 25 ns · c / 2`` (the Ping360 samples every
``sample_period`` ticks of 25 ns from the transmit; ``c`` is ours, the head does not know it).
Confidence rises linearly from 0.5 at the threshold to 1 at twice the threshold's excess.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from pydantic import Field

from rovapp.models import StrictModel

__all__ = [
    "TICK_S",
    "Detection",
    "DetectorConfig",
    "detect_wall",
    "sample_period_for_range",
    "sample_spacing_m",
    "transmit_duration_us",
]

#: One sample-period tick of the Ping360, s.
TICK_S = 25e-9
#: Device limits on sample_period, ticks (2 µs .. 1 ms).
_SAMPLE_PERIOD_MIN, _SAMPLE_PERIOD_MAX = 80, 40_000


class DetectorConfig(StrictModel):
    """Constants of the wall-return detector."""

    blanking_m: float = Field(0.3, ge=0.0, le=10.0, description="ignore returns nearer than, m")
    k_sigma: float = Field(6.0, ge=1.0, le=50.0, description="threshold over floor, in spreads")
    min_excess: float = Field(
        30.0, ge=1.0, le=250.0, description="least threshold over floor, intensity counts"
    )
    peak_window: int = Field(
        20, ge=1, le=200, description="samples searched past the crossing for the peak"
    )


@dataclass(frozen=True, slots=True)
class Detection:
    """A detected return: range (m, ``nan`` if none) and confidence (0..1)."""

    range_m: float
    confidence: float
    floor: float
    threshold: float


def sample_spacing_m(sample_period_ticks: int, speed_of_sound: float) -> float:
    """Range between two samples, m."""
    return sample_period_ticks * TICK_S * speed_of_sound / 2.0


def sample_period_for_range(range_m: float, samples: int, speed_of_sound: float) -> int:
    """The sample period (ticks) covering ``range_m`` with ``samples`` samples, clamped."""
    ticks = round(2.0 * range_m / (samples * speed_of_sound * TICK_S))
    return min(_SAMPLE_PERIOD_MAX, max(_SAMPLE_PERIOD_MIN, ticks))


def transmit_duration_us(sample_period_ticks: int, range_m: float, speed_of_sound: float) -> int:
    """Pulse length as Blue Robotics' firmware engineer recommends (ping-viewer).

    ``max(2.5 · sample period, 8000 · R / c)`` µs, clamped to ``[5, min(500, 64 · period)]``.
    """
    period_us = sample_period_ticks * TICK_S * 1e6
    duration = max(2.5 * period_us, 8000.0 * range_m / speed_of_sound)
    return round(min(max(duration, 5.0), 500.0, 64.0 * period_us))


def detect_wall(
    profile: bytes, sample_period_ticks: int, speed_of_sound: float, config: DetectorConfig
) -> Detection:
    """Find the first strong return of ``profile`` (intensities, first sample nearest)."""
    x = np.frombuffer(profile, dtype=np.uint8)
    spacing = sample_spacing_m(sample_period_ticks, speed_of_sound)
    start = math.ceil(config.blanking_m / spacing) if spacing > 0 else 0
    rest = x[start:]
    n = rest.size
    if n < 3:
        return Detection(math.nan, 0.0, math.nan, math.nan)
    # Intensities are bytes: both medians come from one 256-bin histogram, O(n) and no sort.
    # This runs on the vehicle for every ping, so past the one bincount over the profile all
    # the work is on the 256 bins (the plain form, in tests/sensors/test_detector_fast_path.py,
    # made a second pass over the samples for the deviations; the results are the same).
    counts = np.bincount(rest, minlength=256)
    cum = counts.cumsum()
    half = (n + 1) // 2  # the lower median for even n
    f = int(cum.searchsorted(half))
    floor = float(f)
    # Histogram of |v - floor|: bin d holds the counts of floor + d and floor - d.
    dev = np.zeros(256, dtype=counts.dtype)
    dev[: 256 - f] = counts[f:]
    dev[1 : f + 1] += counts[:f][::-1]
    spread = 1.4826 * float(dev.cumsum().searchsorted(half))
    excess = max(config.k_sigma * spread, config.min_excess)
    threshold = floor + excess
    # Samples are integers, so "at or above the threshold" is "at least its ceiling"; the
    # histogram says whether there is one before the samples are scanned for it.
    least = math.ceil(threshold)  # >= 1: min_excess >= 1
    if least > 255 or cum[255] == cum[least - 1]:
        return Detection(math.nan, 0.0, floor, threshold)
    first = int((rest >= least).argmax())
    # the first local maximum of this return (not the window's global one: a later, stronger
    # return behind the wall must not win); scalar reads from a memoryview, not numpy
    v = memoryview(profile).cast("B")[start:]
    end = min(first + config.peak_window + 1, n)
    peak = first
    while peak + 1 < end and v[peak + 1] >= v[peak]:
        peak += 1
    offset = 0.0
    if 0 < peak < n - 1:
        a, b, c = float(v[peak - 1]), float(v[peak]), float(v[peak + 1])
        denom = a - 2.0 * b + c
        if denom < 0.0:
            offset = max(-0.5, min(0.5, 0.5 * (a - c) / denom))
    index = start + peak + offset
    confidence = min(1.0, 0.5 + 0.5 * (float(v[peak]) - threshold) / excess)
    return Detection(index * spacing, confidence, floor, threshold)
