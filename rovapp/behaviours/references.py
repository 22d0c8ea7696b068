"""The small read-only view of the mission that behaviours steer by.

The mission (:class:`rovapp.mission.Mission`) implements it; behaviours only ever read it, once
per step, so the mission can change its references between cycles without any locking.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum
from typing import Protocol, runtime_checkable

__all__ = ["MissionReferences", "StaticReferences", "WallSide", "wrap_deg"]


class WallSide(StrEnum):
    """Side of the vehicle the followed wall is on (set by the circuit direction)."""

    PORT = "port"
    STARBOARD = "starboard"

    @property
    def away(self) -> float:
        """Sign of a sway command that moves *away* from the wall (+1 = towards starboard)."""
        return 1.0 if self is WallSide.PORT else -1.0


@runtime_checkable
class MissionReferences(Protocol):
    """What the behaviours need from the mission this cycle."""

    @property
    def depth_ref_m(self) -> float:
        """Target depth d_ref, metres, positive down."""
        ...

    @property
    def wall_distance_m(self) -> float | None:
        """Target distance d_w to the followed wall, or ``None`` when no wall is to be held."""
        ...

    @property
    def wall_side(self) -> WallSide:
        """Side of the followed wall."""
        ...

    @property
    def heading_target_deg(self) -> float | None:
        """An explicit heading (turns, scans), or ``None``: align with the wall (β_cp + θ_m)."""
        ...

    @property
    def surge_command(self) -> float:
        """Cruise surge command in [-1, 1] for this phase."""
        ...


@dataclass
class StaticReferences:
    """Fixed references set by hand: station keeping, bench runs and tests without a mission.

    Attributes mirror :class:`MissionReferences`; change them between steps as needed.
    """

    depth_ref_m: float = 1.0
    wall_distance_m: float | None = 0.65
    wall_side: WallSide = WallSide.PORT
    heading_target_deg: float | None = None
    surge_command: float = 0.0


def wrap_deg(angle: float) -> float:
    """Wrap an angle in degrees to [-180, 180)."""
    return (angle + 180.0) % 360.0 - 180.0
