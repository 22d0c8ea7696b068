"""Synthetic sector scans of straight walls and corners (pure geometry, for unit tests)."""

from __future__ import annotations

import math

from rovapp.behaviours.geometry import beam_bearing_deg
from rovapp.behaviours.references import WallSide
from rovapp.messages import SonarScan

SECTOR = (180.0, 172.0, 164.0, 156.0, 148.0)


def wall_ranges(
    distance: float, theta_deg: float = 0.0, side: WallSide = WallSide.PORT
) -> tuple[float, ...]:
    """Ranges to a straight wall ``distance`` away, running ``theta_deg`` off the bow."""
    t = math.radians(theta_deg)
    # Wall direction u = (cos t, sin t) in the body frame (x forward, y starboard); n is its
    # normal pointing from the sonar to the wall; the wall is {p : p·n = distance}.
    normal = (math.sin(t), -math.cos(t)) if side is WallSide.PORT else (-math.sin(t), math.cos(t))
    out = []
    for a in SECTOR:
        b = math.radians(beam_bearing_deg(a, side))
        cos_inc = math.cos(b) * normal[0] + math.sin(b) * normal[1]
        out.append(distance / cos_inc if cos_inc > 1e-6 else math.nan)
    return tuple(out)


def corner_ranges(distance: float, ahead: float) -> tuple[float, ...]:
    """Port wall at ``distance`` and a front wall ``ahead`` metres in front of the sonar."""
    out = []
    for a in SECTOR:
        delta = math.radians(180.0 - a)
        side = distance / math.cos(delta)
        front = ahead / math.sin(delta) if delta > 0 else math.inf
        out.append(min(side, front))
    return tuple(out)


def scan(stamp: float, ranges: tuple[float, ...]) -> SonarScan:
    return SonarScan(stamp, SECTOR, ranges, tuple(1.0 for _ in ranges), "test")
