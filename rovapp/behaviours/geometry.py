"""Sonar sector geometry: beam bearings and the wall line fit that gives θ_m.

The paper's sector angles are 180° (perpendicular to the followed wall) down to 148° (32°
towards the bow). In the body frame (x forward, y starboard) a beam at paper angle ``a`` has
bearing ``90° − a`` from the bow when the wall is on port and ``a − 90°`` when it is on
starboard. Each valid return is a point on the wall; a total-least-squares line through them
gives the wall's direction relative to the bow, θ_m, and its perpendicular distance. TLS rather
than y-on-x regression because the points lie along the wall, which may be at any angle.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from rovapp.behaviours.references import WallSide

__all__ = ["WallFit", "beam_bearing_deg", "fit_wall", "front_distance"]


def beam_bearing_deg(sector_angle_deg: float, side: WallSide) -> float:
    """Bearing from the bow (clockwise +) of a beam at the paper's sector angle."""
    return 90.0 - sector_angle_deg if side is WallSide.PORT else sector_angle_deg - 90.0


@dataclass(frozen=True, slots=True)
class WallFit:
    """A line fitted through sonar returns.

    Attributes:
        theta_deg: wall direction relative to the bow, (-90, 90]; positive = the wall runs
            clockwise of the bow, so β_ref = β_cp + θ_m is the heading parallel to it.
        distance_m: perpendicular distance from the sonar to the line.
        rms_m: RMS perpendicular residual of the points used.
        used: number of returns used.
    """

    theta_deg: float
    distance_m: float
    rms_m: float
    used: int


def _fit(points: Sequence[tuple[float, float]]) -> WallFit:
    n = len(points)
    mx = sum(p[0] for p in points) / n
    my = sum(p[1] for p in points) / n
    sxx = sum((p[0] - mx) ** 2 for p in points)
    syy = sum((p[1] - my) ** 2 for p in points)
    sxy = sum((p[0] - mx) * (p[1] - my) for p in points)
    # Principal axis of the 2-D scatter (closed-form TLS).
    phi = 0.5 * math.atan2(2.0 * sxy, sxx - syy)
    dx, dy = math.cos(phi), math.sin(phi)
    if dx < 0 or (dx == 0 and dy < 0):
        dx, dy = -dx, -dy
    normal = (-dy, dx)
    residuals = [(p[0] - mx) * normal[0] + (p[1] - my) * normal[1] for p in points]
    rms = math.sqrt(sum(r * r for r in residuals) / n)
    distance = abs(mx * normal[0] + my * normal[1])
    theta = math.degrees(math.atan2(dy, dx))
    if theta <= -90.0:
        theta += 180.0
    return WallFit(theta, distance, rms, n)


def fit_wall(
    angles_deg: Sequence[float],
    ranges_m: Sequence[float],
    side: WallSide,
    *,
    min_points: int = 3,
    max_rms_m: float = 0.05,
) -> WallFit | None:
    """Fit the followed wall through the valid returns of one sector scan.

    Returns are used from the perpendicular beam forwards. When the residual is too large
    (near a corner the forward beams hit the next wall), the most forward return is dropped
    until the fit is good or only ``min_points`` remain.

    Args:
        angles_deg: the paper's sector angles of the beams.
        ranges_m: ranges, ``nan`` (or non-positive) where there was no return.
        side: side of the followed wall.
        min_points: fewest returns a fit may use.
        max_rms_m: largest acceptable RMS residual.

    Returns:
        The fit, or ``None`` if fewer than ``min_points`` valid returns remain or the best fit
        is still worse than ``max_rms_m``.
    """
    beams = sorted(
        ((a, r) for a, r in zip(angles_deg, ranges_m, strict=True) if math.isfinite(r) and r > 0.0),
        key=lambda ar: -ar[0],  # perpendicular (180°) first, bow-most last
    )
    points = []
    for a, r in beams:
        b = math.radians(beam_bearing_deg(a, side))
        points.append((r * math.cos(b), r * math.sin(b)))
    while len(points) >= max(2, min_points):
        fit = _fit(points)
        if fit.rms_m <= max_rms_m:
            return fit
        points.pop()
    return None


def front_distance(
    angles_deg: Sequence[float], ranges_m: Sequence[float], *, shortfall: float = 0.2
) -> float | None:
    """How far ahead of the sonar a wall across the path is; ``None`` if none is in view.

    Along a straight wall a beam δ forward of perpendicular reads r₀/cos δ. A return more
    than ``shortfall`` (relative) shorter than that hit something ahead — the next wall at a
    corner — and its along-track component r·sin δ is how far ahead that is.

    Args:
        angles_deg: the paper's sector angles; must include the perpendicular 180° beam.
        ranges_m: ranges, ``nan`` where there was no return.
        shortfall: relative shortfall that counts as "something ahead".

    Returns:
        The nearest such along-track distance in metres, or ``None``.
    """
    beams = dict(zip(angles_deg, ranges_m, strict=True))
    r0 = beams.get(180.0)
    if r0 is None or not math.isfinite(r0) or r0 <= 0:
        return None
    ahead = []
    for angle, rng in beams.items():
        delta = math.radians(180.0 - angle)
        if angle >= 180.0 or not math.isfinite(rng) or rng <= 0:
            continue
        if rng < (1.0 - shortfall) * r0 / math.cos(delta):
            ahead.append(rng * math.sin(delta))
    return min(ahead) if ahead else None
