"""Interval type-2 fuzzy sets: each gives a lower and an upper membership grade per input.

* :class:`IT2Gaussian` — Gaussian primary MF with a fixed mean and an uncertain width
  [σ1, σ2] (the paper's Eq. 3): the lower MF uses σ1, the upper MF σ2.
* :class:`IT2Triangular` — triangular upper MF with a narrower (and optionally lower) triangle
  inside it as the lower MF; the footprint of uncertainty (FOU) is the area between them. This
  is the set of the IT2 fuzzy PD controllers.

Both hold numpy arrays of parameters, so one object can describe a whole rule base (for
example means of shape (M, N) for M rules over N inputs) and evaluates vectorised.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from rovapp.fuzzy.membership import gaussian_log, triangular

__all__ = ["IT2Gaussian", "IT2Triangular"]

Array = NDArray[np.float64]


@dataclass(frozen=True)
class IT2Gaussian:
    """Gaussian IT2 set(s) with fixed mean and uncertain width (Eq. 3 of the paper).

    Attributes:
        mean: centres m.
        sigma_lower: σ1 > 0, width of the lower MF.
        sigma_upper: σ2 ≥ σ1, width of the upper MF.
    """

    mean: Array
    sigma_lower: Array
    sigma_upper: Array

    @classmethod
    def from_arrays(
        cls, mean: ArrayLike, sigma_lower: ArrayLike, sigma_upper: ArrayLike
    ) -> IT2Gaussian:
        """Build from array-likes, checking 0 < σ1 ≤ σ2 and equal shapes.

        Raises:
            ValueError: non-positive or inverted widths, non-finite values or shape mismatch.
        """
        m = np.asarray(mean, dtype=np.float64)
        s1 = np.asarray(sigma_lower, dtype=np.float64)
        s2 = np.asarray(sigma_upper, dtype=np.float64)
        if not (m.shape == s1.shape == s2.shape):
            raise ValueError(f"shape mismatch: mean {m.shape}, σ1 {s1.shape}, σ2 {s2.shape}")
        if not (np.all(np.isfinite(m)) and np.all(np.isfinite(s1)) and np.all(np.isfinite(s2))):
            raise ValueError("IT2 Gaussian parameters must be finite")
        if np.any(s1 <= 0) or np.any(s2 < s1):
            raise ValueError("IT2 Gaussian widths must satisfy 0 < sigma_lower <= sigma_upper")
        return cls(m, s1, s2)

    def log_membership(self, x: ArrayLike) -> tuple[Array, Array]:
        """Log lower and log upper grades of ``x`` (broadcast against the parameters)."""
        return gaussian_log(x, self.mean, self.sigma_lower), gaussian_log(
            x, self.mean, self.sigma_upper
        )

    def membership(self, x: ArrayLike) -> tuple[Array, Array]:
        """Lower and upper grades of ``x``; lower ≤ upper everywhere."""
        lo, up = self.log_membership(x)
        return np.exp(lo), np.exp(up)


@dataclass(frozen=True)
class IT2Triangular:
    """Triangular IT2 set(s): an upper triangle containing a lower triangle of equal apex.

    The upper MF is the triangle (a, b, c) of height 1; the lower MF is the triangle
    (lower_a, b, lower_c) of height ``lower_height``, with a ≤ lower_a ≤ b ≤ lower_c ≤ c. Feet
    may be ±inf for shoulders (outer sets of a partition), in which case the lower MF of a
    shoulder is also a shoulder of height ``lower_height``.

    Attributes:
        a: left foot of the upper MF.
        b: apex (shared).
        c: right foot of the upper MF.
        lower_a: left foot of the lower MF.
        lower_c: right foot of the lower MF.
        lower_height: height of the lower MF, in (0, 1].
    """

    a: Array
    b: Array
    c: Array
    lower_a: Array
    lower_c: Array
    lower_height: Array

    @classmethod
    def from_fou(
        cls,
        a: ArrayLike,
        b: ArrayLike,
        c: ArrayLike,
        *,
        fou: ArrayLike = 0.2,
        lower_height: ArrayLike = 1.0,
    ) -> IT2Triangular:
        """Build from the upper triangle and a relative FOU width.

        The lower triangle's feet are moved towards the apex by ``fou`` times each half-width:
        ``lower_a = a + fou·(b − a)``, ``lower_c = c − fou·(c − b)``. ``fou = 0`` with
        ``lower_height = 1`` is a type-1 triangle.

        Args:
            a: left foot (−inf for a left shoulder).
            b: apex.
            c: right foot (+inf for a right shoulder).
            fou: relative width of the footprint of uncertainty, in [0, 1).
            lower_height: height of the lower MF, in (0, 1].

        Raises:
            ValueError: unordered feet, fou outside [0, 1) or height outside (0, 1].
        """
        av, bv, cv = (np.asarray(p, dtype=np.float64) for p in (a, b, c))
        fv = np.asarray(fou, dtype=np.float64)
        hv = np.asarray(lower_height, dtype=np.float64)
        if np.any(av > bv) or np.any(bv > cv) or not np.all(np.isfinite(bv)):
            raise ValueError("triangular IT2 set needs a <= b <= c with a finite apex b")
        if np.any(fv < 0) or np.any(fv >= 1):
            raise ValueError("fou must be in [0, 1)")
        if np.any(hv <= 0) or np.any(hv > 1):
            raise ValueError("lower_height must be in (0, 1]")
        # Infinite feet stay infinite (shoulders); finite ones move inwards.
        la = np.where(np.isfinite(av), av + fv * (bv - np.where(np.isfinite(av), av, 0.0)), av)
        lc = np.where(np.isfinite(cv), cv - fv * (np.where(np.isfinite(cv), cv, 0.0) - bv), cv)
        shape = np.broadcast_shapes(av.shape, bv.shape, cv.shape, fv.shape, hv.shape)
        return cls(
            *(np.broadcast_to(p, shape).astype(np.float64) for p in (av, bv, cv, la, lc, hv))
        )

    def membership(self, x: ArrayLike) -> tuple[Array, Array]:
        """Lower and upper grades of ``x`` (broadcast against the parameters)."""
        upper = triangular(x, self.a, self.b, self.c)
        lower = self.lower_height * triangular(x, self.lower_a, self.b, self.lower_c)
        return lower, upper
