"""A small synthetic wall/corner sonar set for tests and benchmarks (no simulator needed).

Beam k looks ``8·k`` degrees forward of the perpendicular to the followed wall. Along a wall
at distance d the ranges are ``d / cos φ``; near a corner a front wall at distance f cuts the
forward beams short at ``f / sin φ``. Records with the front wall close enough to shorten the
most forward beam are corners (label 1). Gaussian range noise is added.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from rovapp.classifier.dataset import ANGLES_DEG

__all__ = ["synthetic_sonar"]


def synthetic_sonar(
    n: int = 788, *, seed: int = 0, noise_m: float = 0.03
) -> tuple[NDArray[np.float64], NDArray[np.int64], NDArray[np.float64]]:
    """Generate ``n`` records of the five-beam sector.

    Args:
        n: number of records.
        seed: random seed.
        noise_m: standard deviation of the range noise in metres.

    Returns:
        ``(ranges (n, 5) in metres, labels (n,), depth (n,))``.
    """
    rng = np.random.default_rng(seed)
    phi = np.deg2rad(ANGLES_DEG[0] - np.asarray(ANGLES_DEG))
    d = rng.uniform(0.4, 1.6, size=(n, 1))
    # Front wall distance relative to d: about a third of the records are corners.
    front = d * rng.uniform(0.2, 1.4, size=(n, 1))
    wall = d / np.cos(phi)
    with np.errstate(divide="ignore"):
        cut = np.where(phi > 0, front / np.sin(np.maximum(phi, 1e-12)), np.inf)
    ranges = np.minimum(wall, cut)
    labels = (cut[:, -1] < wall[:, -1]).astype(np.int64)
    ranges = np.clip(ranges + rng.normal(0.0, noise_m, size=ranges.shape), 0.1, 30.0)
    return ranges, labels, rng.uniform(0.0, 2.5, size=n)
