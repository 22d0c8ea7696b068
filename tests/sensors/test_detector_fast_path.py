"""``detect_wall`` (rewritten for speed) gives exactly what its plain form gives.

The detector runs on the vehicle for every Ping360 ping, so it was rewritten to do one pass
over the samples (the deviation histogram now comes from the intensity histogram, the first
crossing from the histogram and one ``argmax``, the peak walk from a memoryview). The plain
form below is the detector as it was before; every field of every detection must match to the
bit, including the ``nan`` of "no return".
"""

from __future__ import annotations

import math
import struct

import numpy as np
import numpy.typing as npt
import pytest

from rovapp.sensors.sonar_detector import (
    Detection,
    DetectorConfig,
    detect_wall,
    sample_spacing_m,
)


def _histogram_median(counts: npt.NDArray[np.intp], n: int) -> float:
    return float(np.searchsorted(np.cumsum(counts), (n + 1) // 2))


def _reference_detect_wall(
    profile: bytes, sample_period_ticks: int, speed_of_sound: float, config: DetectorConfig
) -> Detection:
    x = np.frombuffer(profile, dtype=np.uint8)
    spacing = sample_spacing_m(sample_period_ticks, speed_of_sound)
    start = math.ceil(config.blanking_m / spacing) if spacing > 0 else 0
    rest = x[start:]
    if rest.size < 3:
        return Detection(math.nan, 0.0, math.nan, math.nan)
    floor = _histogram_median(np.bincount(rest, minlength=256), rest.size)
    deviation = np.abs(rest.astype(np.int16) - int(floor))
    spread = 1.4826 * _histogram_median(np.bincount(deviation, minlength=256), rest.size)
    excess = max(config.k_sigma * spread, config.min_excess)
    threshold = floor + excess
    above = np.flatnonzero(rest >= threshold)
    if above.size == 0:
        return Detection(math.nan, 0.0, floor, threshold)
    first = int(above[0])
    window = rest[first : first + config.peak_window + 1]
    peak = first
    while peak + 1 < first + window.size and rest[peak + 1] >= rest[peak]:
        peak += 1
    offset = 0.0
    if 0 < peak < rest.size - 1:
        a, b, c = float(rest[peak - 1]), float(rest[peak]), float(rest[peak + 1])
        denom = a - 2.0 * b + c
        if denom < 0.0:
            offset = max(-0.5, min(0.5, 0.5 * (a - c) / denom))
    index = start + peak + offset
    confidence = min(1.0, 0.5 + 0.5 * (float(rest[peak]) - threshold) / excess)
    return Detection(index * spacing, confidence, floor, threshold)


def _bits(d: Detection) -> bytes:
    return struct.pack("<4d", d.range_m, d.confidence, d.floor, d.threshold)


def _profiles(rs: np.random.Generator) -> list[npt.NDArray[np.uint8]]:
    out = []
    for _ in range(1500):
        n = int(rs.choice([3, 40, 200, 600, 1200]))
        level, sigma = rs.uniform(0.0, 120.0), rs.choice([0.0, 1.0, 4.0, 30.0, 90.0])
        x = rs.normal(level, sigma, n)
        for _ in range(int(rs.integers(0, 4))):  # returns, some saturated, some wide
            at, width = rs.uniform(0, n), rs.uniform(0.5, 6.0)
            x += rs.uniform(10.0, 400.0) * np.exp(-0.5 * ((np.arange(n) - at) / width) ** 2)
        if rs.random() < 0.3:
            x[: int(rs.integers(1, 30))] = 255.0  # ringdown
        if rs.random() < 0.2:
            x = np.round(x / 20.0) * 20.0  # plateaus: ties on the peak walk
        out.append(np.clip(x, 0.0, 255.0).astype(np.uint8))
    out += [np.full(600, v, np.uint8) for v in (0, 1, 128, 254, 255)]
    return out


def test_detector_is_bit_identical_to_the_plain_form() -> None:
    rs = np.random.default_rng(5)
    found = 0
    for x in _profiles(rs):
        cfg = DetectorConfig(
            blanking_m=float(rs.choice([0.0, 0.05, 0.3, 3.0])),
            k_sigma=float(rs.choice([1.0, 6.0, 50.0])),
            min_excess=float(rs.choice([1.0, 30.0, 250.0])),
            peak_window=int(rs.choice([1, 20, 200])),
        )
        period = int(rs.choice([80, 222, 1000]))
        want = _reference_detect_wall(x.tobytes(), period, 1500.0, cfg)
        assert _bits(detect_wall(x.tobytes(), period, 1500.0, cfg)) == _bits(want)
        found += math.isfinite(want.range_m)
    assert 300 < found < 1400  # both branches, many times each


@pytest.mark.parametrize("kind", [bytes, bytearray, np.asarray])
def test_detector_takes_any_byte_buffer(kind: object) -> None:
    x = np.full(600, 20, dtype=np.uint8)
    x[200:203] = (90, 120, 90)
    want = _reference_detect_wall(x.tobytes(), 100, 1500.0, DetectorConfig(blanking_m=0.1))
    got = detect_wall(kind(x.tobytes()), 100, 1500.0, DetectorConfig(blanking_m=0.1))  # type: ignore[operator]
    assert math.isfinite(want.range_m) and _bits(got) == _bits(want)
