"""First-return detection in a scanning-sonar echo profile, as a driver does it on the device data.

Steps: estimate the noise floor (median of the profile, robust because a wall occupies a small
fraction of the samples), smooth with a short moving average (about one pulse length) to tame
speckle, skip the blanking zone (transducer ring-down), take the first sample whose smoothed
intensity exceeds the floor by ``threshold`` counts, then refine the leading edge to a fraction
of a sample: the crossing of the level halfway between the floor and the echo's local peak,
interpolated linearly between the two samples around it.

Pure numpy, no I/O: shared by the data-set generator and available to the Ping360 driver (the
sensors room has no detector of its own yet; moving this module there is fine).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

__all__ = ["EchoDetection", "detect_first_return", "sample_spacing_m"]

_TICK_S = 25e-9


@dataclass(frozen=True, slots=True)
class EchoDetection:
    """A detected first return.

    Attributes:
        range_m: range of the leading edge, metres.
        index: fractional sample index of the leading edge (sample i lies at i · spacing).
        peak: smoothed peak intensity of the echo, counts.
        floor: noise floor estimate, counts.
    """

    range_m: float
    index: float
    peak: float
    floor: float


def sample_spacing_m(sample_period_ticks: int, speed_of_sound: float) -> float:
    """Metres between samples: sample_period · 25 ns · c / 2."""
    return sample_period_ticks * _TICK_S * speed_of_sound / 2.0


def detect_first_return(
    profile: NDArray[np.uint8] | NDArray[np.float64],
    spacing_m: float,
    *,
    blanking_m: float = 0.3,
    threshold: float = 40.0,
    smooth: int = 5,
    peak_window: int = 40,
) -> EchoDetection | None:
    """Find the first strong return after the blanking zone.

    Args:
        profile: echo intensities, nearest sample first.
        spacing_m: metres per sample (see :func:`sample_spacing_m`).
        blanking_m: ignore everything nearer than this (ring-down).
        threshold: counts above the noise floor a smoothed sample must reach.
        smooth: moving-average width in samples (≈ the transmit pulse length).
        peak_window: samples after the threshold crossing searched for the echo's peak.

    Returns:
        the detection, or ``None`` when no sample beyond the blanking zone is strong enough.
    """
    x = np.asarray(profile, dtype=np.float64)
    n = x.shape[0]
    if n == 0 or spacing_m <= 0.0:
        return None
    floor = float(np.median(x))
    k = max(1, int(smooth))
    s = np.convolve(x, np.ones(k) / k, mode="same") if k > 1 else x
    start = min(n, int(np.ceil(blanking_m / spacing_m)))
    above = np.flatnonzero(s[start:] >= floor + threshold)
    if above.size == 0:
        return None
    i = start + int(above[0])
    peak = float(s[i : min(n, i + peak_window)].max())
    half = 0.5 * (floor + peak)
    # Walk back from the crossing to the half-level edge (never into the blanking zone).
    j = i
    while j > start and s[j - 1] >= half:
        j -= 1
    while j < n - 1 and s[j] < half:
        j += 1
    if j > start and s[j] != s[j - 1]:
        frac = (half - s[j - 1]) / (s[j] - s[j - 1])
        edge = (j - 1) + min(max(frac, 0.0), 1.0)
    else:
        edge = float(j)
    return EchoDetection(range_m=edge * spacing_m, index=edge, peak=peak, floor=floor)
