"""Beam geometry shared by the acoustic models: mount offsets and ray fans."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

__all__ = ["beam_directions", "sensor_origin"]


def sensor_origin(
    position: tuple[float, float, float],
    rot: tuple[float, ...],
    offset: tuple[float, float, float],
) -> tuple[float, float, float]:
    """Tank-frame position of a sensor mounted at body ``offset`` on a body at ``position``."""
    ox, oy, oz = offset
    return (
        position[0] + rot[0] * ox + rot[1] * oy + rot[2] * oz,
        position[1] + rot[3] * ox + rot[4] * oy + rot[5] * oz,
        position[2] + rot[6] * ox + rot[7] * oy + rot[8] * oz,
    )


def beam_directions(
    bearings_rad: NDArray[np.float64],
    elevations_rad: NDArray[np.float64],
    rot: tuple[float, ...],
) -> NDArray[np.float64]:
    """Tank-frame unit vectors of rays given in the body frame.

    Args:
        bearings_rad: bearing of each ray from the bow, clockwise positive, shape (K,).
        elevations_rad: elevation of each ray, up positive, shape (K,).
        rot: body→tank rotation matrix, row-major 9 floats.

    Returns:
        array of shape (K, 3).
    """
    ce = np.cos(elevations_rad)
    body = np.empty((bearings_rad.shape[0], 3))
    body[:, 0] = ce * np.cos(bearings_rad)
    body[:, 1] = ce * np.sin(bearings_rad)
    body[:, 2] = -np.sin(elevations_rad)  # FRD: up is -z
    r = np.asarray(rot).reshape(3, 3)
    out: NDArray[np.float64] = body @ r.T
    return out
