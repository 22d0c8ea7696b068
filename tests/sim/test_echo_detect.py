"""The first-return detector on synthetic profiles."""

from __future__ import annotations

import numpy as np
import pytest

from rovapp.sim.echo_detect import detect_first_return, sample_spacing_m


def _profile(edge: float, n: int = 400, floor: float = 20.0, level: float = 180.0) -> np.ndarray:
    i = np.arange(n, dtype=np.float64)
    # Ramp over one sample at the (fractional) edge, then a 20-sample echo.
    x = np.clip(i - edge + 0.5, 0.0, 1.0) * (level - floor) + floor
    x[int(edge) + 20 :] = floor
    return x


@pytest.mark.parametrize("edge", [100.0, 100.25, 100.5, 157.8])
def test_subsample_edge(edge: float) -> None:
    det = detect_first_return(_profile(edge), 0.0075)
    assert det is not None
    assert det.index == pytest.approx(edge, abs=0.3)
    assert det.range_m == pytest.approx(det.index * 0.0075)
    assert det.floor == pytest.approx(20.0)


def test_blanking_hides_ring_down_and_no_echo_is_none() -> None:
    x = np.full(400, 20.0)
    x[:30] = 200.0  # ring-down inside the first 0.3 m (40 samples)
    assert detect_first_return(x, 0.0075) is None
    x[200:210] = 200.0
    det = detect_first_return(x, 0.0075)
    assert det is not None
    assert det.index == pytest.approx(200.0, abs=1.0)


def test_weak_bump_below_threshold_is_ignored() -> None:
    x = _profile(250.0)
    x[120:125] = 45.0  # 25 counts over the floor, under the 40-count threshold
    det = detect_first_return(x, 0.0075)
    assert det is not None
    assert det.index == pytest.approx(250.0, abs=0.3)


def test_sample_spacing() -> None:
    assert sample_spacing_m(400, 1500.0) == pytest.approx(0.0075)  # the paper's resolution
