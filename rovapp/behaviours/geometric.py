"""A non-learned wall/corner model from the sector geometry, with the classifier's interface.

Along a straight wall a beam at ``δ`` degrees forward of perpendicular reads ``r₀ / cos δ``
(``r₀`` the perpendicular range); near a corner the forward beams hit the next wall and read
short. The model turns the largest relative shortfall over the forward beams into a corner
probability with a logistic ramp. It is a baseline and a fallback when no trained model file is
available (``model = "geometric"``), not a substitute for the FIT2-FELM classifier: it assumes
the vehicle is roughly parallel to the wall.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["GeometricContourModel"]


class GeometricContourModel:
    """Corner probability from the forward beams' shortfall against a straight wall.

    Args:
        angles_deg: the paper's sector angles, in the column order of the inputs.
        shortfall: relative shortfall at which the corner probability is 0.5.
        sharpness: slope of the logistic ramp (per unit of relative shortfall).
    """

    classes_ = np.array([0, 1])

    def __init__(
        self,
        angles_deg: Sequence[float] = (180.0, 172.0, 164.0, 156.0, 148.0),
        *,
        shortfall: float = 0.08,
        sharpness: float = 40.0,
    ) -> None:
        self.angles_deg = tuple(float(a) for a in angles_deg)
        if 180.0 not in self.angles_deg:
            raise ValueError("the sector must contain the perpendicular beam (180°)")
        self._perp = self.angles_deg.index(180.0)
        self._cos = np.cos(np.radians(180.0 - np.asarray(self.angles_deg)))
        self.shortfall = shortfall
        self.sharpness = sharpness

    def predict_proba(self, X: ArrayLike) -> NDArray[np.float64]:
        """Probabilities ``[p(wall), p(corner)]`` of shape (P, 2) for ranges X of shape (P, N)."""
        x = np.asarray(X, dtype=np.float64)
        if x.ndim != 2 or x.shape[1] != len(self.angles_deg):
            raise ValueError(f"X must be (P, {len(self.angles_deg)}), got {x.shape}")
        expected = x[:, self._perp : self._perp + 1] / self._cos[None, :]
        rel = 1.0 - x / np.where(expected > 0, expected, math.inf)
        worst = np.max(np.delete(rel, self._perp, axis=1), axis=1)
        p = 1.0 / (1.0 + np.exp(-self.sharpness * (worst - self.shortfall)))
        return np.stack([1.0 - p, p], axis=1)
