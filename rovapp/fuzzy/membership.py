"""Type-1 membership functions, vectorised over any array shape.

Every function broadcasts its parameters against ``x`` with numpy's rules, so a (P, 1, N) input
against (M, N) parameters gives the (P, M, N) membership grades of P samples in M rules.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["gaussian", "gaussian_log", "trapezoidal", "triangular"]

Array = NDArray[np.float64]


def gaussian_log(x: ArrayLike, mean: ArrayLike, sigma: ArrayLike) -> Array:
    """Natural log of the Gaussian membership grade, ``-(x - mean)² / (2 σ²)``.

    Products of many grades are sums of these logs, which do not underflow (see
    :mod:`rovapp.fuzzy.firing`).

    Args:
        x: input values.
        mean: centre of the set (broadcast against ``x``).
        sigma: width, > 0 (broadcast against ``x``).

    Returns:
        Log grades, ≤ 0, of the broadcast shape.
    """
    z = (np.asarray(x, dtype=np.float64) - np.asarray(mean, dtype=np.float64)) / np.asarray(
        sigma, dtype=np.float64
    )
    out: Array = -0.5 * z * z
    return out


def gaussian(x: ArrayLike, mean: ArrayLike, sigma: ArrayLike) -> Array:
    """Gaussian membership grade ``exp(-(x - mean)² / (2 σ²))`` with height 1.

    Args:
        x: input values.
        mean: centre of the set.
        sigma: width, > 0.

    Returns:
        Grades in [0, 1] of the broadcast shape.
    """
    return np.exp(gaussian_log(x, mean, sigma))


def _rising(x: Array, a: Array, b: Array) -> Array:
    # Ramp from 0 at a to 1 at b. An infinite foot (a = -inf) is a shoulder: 1 everywhere below b.
    # A vertical edge (a == b) is a step; the guarded width keeps 0/0 out of the computation.
    width = b - a
    finite = np.isfinite(width) & (width > 0)
    w = np.where(finite, width, 1.0)
    # Clip before dividing: with a tiny width the quotient would overflow.
    ramp = np.clip(x - np.where(finite, a, 0.0), 0.0, w) / w
    step = (x >= b).astype(np.float64)
    shoulder = np.isneginf(a)
    return np.where(shoulder, 1.0, np.where(finite, ramp, step))


def trapezoidal(x: ArrayLike, a: ArrayLike, b: ArrayLike, c: ArrayLike, d: ArrayLike) -> Array:
    """Trapezoidal membership grade: 0 below ``a``, up to 1 on [b, c], down to 0 at ``d``.

    Requires ``a ≤ b ≤ c ≤ d``. ``a = b = -inf`` makes a left shoulder (1 for every x ≤ c) and
    ``c = d = +inf`` a right shoulder, the usual outer sets of a controller's input partition.

    Args:
        x: input values.
        a: left foot.
        b: left end of the core.
        c: right end of the core.
        d: right foot.

    Returns:
        Grades in [0, 1] of the broadcast shape.
    """
    xv = np.asarray(x, dtype=np.float64)
    av, bv, cv, dv = (np.asarray(p, dtype=np.float64) for p in (a, b, c, d))
    left = _rising(xv, av, bv)
    # The falling edge is the rising edge of the mirror image.
    right = _rising(-xv, -dv, -cv)
    return np.minimum(left, right)


def triangular(x: ArrayLike, a: ArrayLike, b: ArrayLike, c: ArrayLike) -> Array:
    """Triangular membership grade with feet ``a``, ``c`` and apex ``b`` (height 1).

    Requires ``a ≤ b ≤ c``; an infinite foot makes a shoulder as in :func:`trapezoidal`.

    Args:
        x: input values.
        a: left foot.
        b: apex.
        c: right foot.

    Returns:
        Grades in [0, 1] of the broadcast shape.
    """
    return trapezoidal(x, a, b, b, c)
