"""What the mission publishes: its phase and progress, and its requests to the output stage."""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum
from typing import Literal

from rovapp.bus import Topic

__all__ = ["MISSION_STATUS", "VEHICLE_REQUEST", "MissionStatus", "Phase", "VehicleRequest"]


class Phase(StrEnum):
    """Mission phases."""

    SCAN = "scan"
    ALIGN = "align"
    APPROACH = "approach"
    FOLLOW = "follow"
    TURN = "turn"
    REACQUIRE = "reacquire"
    DEPTH_CHANGE = "depth_change"
    SURFACE = "surface"
    FINISHED = "finished"


@dataclass(frozen=True, slots=True)
class MissionStatus:
    """Mission progress, published every control cycle."""

    stamp: float
    phase: Phase
    wall: int  # 1..4, 0 while not yet on a wall
    depth_index: int
    depth_ref_m: float
    wall_distance_m: float | None
    circuits_completed: int  # over all depths
    circuits_planned: int
    walls_in_circuit: int
    corners_detected: int  # by the contour classification
    corners_forced: int  # by the front-distance safety net
    finished: bool = False
    aborted: bool = False
    reason: str = ""


@dataclass(frozen=True, slots=True)
class VehicleRequest:
    """A request to the output stage: ``neutral`` thrust, then ``disarm``."""

    stamp: float
    action: Literal["neutral", "disarm"]
    reason: str


MISSION_STATUS = Topic("mission.status", MissionStatus)
VEHICLE_REQUEST = Topic("mission.vehicle_request", VehicleRequest)
