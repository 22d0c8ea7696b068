"""``[mission]``: the plan (directions, depths, d_w, speeds, tolerances) and the phase timeouts."""

from __future__ import annotations

from typing import Literal

from pydantic import Field, field_validator

from rovapp.behaviours.references import WallSide
from rovapp.models import StrictModel

__all__ = ["MissionConfig", "MissionTimeouts"]


class MissionTimeouts(StrictModel):
    """Longest time each phase may take, seconds; exceeding one aborts the mission."""

    scan_s: float = Field(90.0, gt=0, le=3600)
    align_s: float = Field(40.0, gt=0, le=3600)
    approach_s: float = Field(90.0, gt=0, le=3600)
    wall_s: float = Field(240.0, gt=0, le=3600, description="following one wall")
    turn_s: float = Field(40.0, gt=0, le=3600)
    reacquire_s: float = Field(40.0, gt=0, le=3600)
    depth_change_s: float = Field(120.0, gt=0, le=3600)
    surface_s: float = Field(120.0, gt=0, le=3600)
    mission_s: float = Field(3600.0, gt=0, le=86400, description="the whole mission")


class MissionConfig(StrictModel):
    """``[mission]``: the plan of the paper's experiment by default."""

    direction: Literal["1-2-3-4", "4-3-2-1"] = Field(
        "1-2-3-4",
        description="1-2-3-4: clockwise, wall on port (sensors on port); 4-3-2-1: anticlockwise,"
        " wall on starboard (sensors must be mounted on starboard)",
    )
    circuits_per_depth: int = Field(2, ge=1, le=100)
    depths_m: tuple[float, ...] = Field((0.0, 2.0), min_length=1, description="d_ref per leg")
    wall_distance_m: dict[int, float] = Field(
        default_factory=lambda: {1: 0.65, 2: 0.65, 3: 0.65, 4: 0.65},
        description="d_w per wall 1..4 (paper: 0.65 m; one run 1.5 m along wall 4)",
    )
    cruise_surge: float = Field(
        0.077, gt=0, le=1, description="surge command along a wall (≈0.12 m/s in the sim)"
    )
    brake_s: float = Field(
        1.0, ge=0, le=10, description="reverse surge this long when a turn starts (no coasting)"
    )
    brake_surge: float = Field(
        0.1, ge=0, le=1, description="magnitude of that reverse surge (sim: stops from cruise)"
    )
    turn_clearance_m: float = Field(
        0.45,
        ge=0,
        le=5,
        description="back off until the next wall is this far ahead of the sonar, then turn",
    )
    tank_north_deg: float = Field(
        0.0, ge=-360, le=360, description="compass heading of tank north (+x, wall 1's normal)"
    )
    acquire: bool = Field(True, description="start with SCAN (random pose); else APPROACH")
    scan_yaw_rate_deg_s: float = Field(20.0, gt=0, le=90, description="turn rate of SCAN")
    heading_tolerance_deg: float = Field(5.0, gt=0, le=45, description="turn/align done within")
    distance_tolerance_m: float = Field(0.08, gt=0, le=1, description="approach done within")
    depth_tolerance_m: float = Field(0.08, gt=0, le=1, description="depth change done within")
    settle_s: float = Field(2.0, ge=0, le=60, description="a tolerance must hold this long")
    corner_confidence: float = Field(
        0.5,
        ge=0.5,
        le=1,
        description="turn when the n_s-averaged corner output reaches this (the paper's decision "
        "rule: the class with the larger averaged output, i.e. 0.5)",
    )
    min_wall_time_s: float = Field(4.0, ge=0, le=600, description="no corner before this")
    front_stop_m: float = Field(
        0.38, ge=0, le=5, description="wall this close ahead of the sonar forces a turn (0: off)"
    )
    min_leg_depth_m: float = Field(
        0.4,
        ge=0,
        le=10,
        description="legs shallower than this run at this depth: at 0.0 m the sonar head (about "
        "0.2 m above the depth sensor) is out of the water",
    )
    surface_depth_m: float = Field(0.0, ge=-1, le=10, description="SURFACE target depth")
    surfaced_below_m: float = Field(0.15, gt=0, le=5, description="surfaced when shallower")
    sensor_max_age_s: float = Field(1.0, gt=0, le=30, description="staleness of mission inputs")
    timeouts: MissionTimeouts = Field(default_factory=MissionTimeouts)

    @field_validator("wall_distance_m")
    @classmethod
    def _four_walls(cls, v: dict[int, float]) -> dict[int, float]:
        if set(v) != {1, 2, 3, 4}:
            raise ValueError("give d_w for exactly the walls 1, 2, 3 and 4")
        if any(not 0.2 <= d <= 20 for d in v.values()):
            raise ValueError("d_w must be within 0.2..20 m")
        return v

    @property
    def wall_side(self) -> WallSide:
        """Side of the followed wall for the circuit direction."""
        return WallSide.PORT if self.direction == "1-2-3-4" else WallSide.STARBOARD
