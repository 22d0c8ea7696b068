"""Immutable snapshots the simulator hands out: vehicle state, sensor readings, ground truth.

Everything here is a frozen, slotted dataclass of plain floats and tuples so a snapshot can be
passed between tasks (or processes) without copying or locking and costs little to build at the
physics rate.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["Bar30Reading", "GroundTruth", "Ping1DReading", "VehicleState"]


@dataclass(frozen=True, slots=True)
class VehicleState:
    """Kinematic state of the simulated vehicle at one instant.

    Attributes:
        t: simulation time in seconds since the last reset.
        position: tank frame NED position of the body origin in metres: x north, y east,
            z down (= depth of the body origin below the surface).
        attitude: roll, pitch, yaw in radians (ZYX Euler angles); yaw 0 = tank north (+x),
            clockwise seen from above positive, wrapped to (-π, π].
        velocity: body-frame linear velocity u (forward), v (starboard), w (down) in m/s.
        rates: body-frame angular rates p, q, r in rad/s.
        collisions: number of contacts with walls, floor or obstacles since the last reset.
    """

    t: float
    position: tuple[float, float, float]
    attitude: tuple[float, float, float]
    velocity: tuple[float, float, float]
    rates: tuple[float, float, float]
    collisions: int


@dataclass(frozen=True, slots=True)
class Ping1DReading:
    """One Ping1D measurement, as the device's ``distance`` message reports it.

    Attributes:
        distance_m: reported distance in metres (0 when not ``valid``).
        confidence: confidence in percent, 0..100.
        valid: False on a dropout or when nothing lies inside the device's range window.
    """

    distance_m: float
    confidence: int
    valid: bool


@dataclass(frozen=True, slots=True)
class Bar30Reading:
    """One Bar30 (MS5837-30BA) measurement.

    Attributes:
        pressure_pa: absolute pressure in pascals, quantised to the sensor's 0.2 mbar step.
        temperature_c: water temperature in degrees Celsius, quantised to 0.01 °C.
    """

    pressure_pa: float
    temperature_c: float


@dataclass(frozen=True, slots=True)
class GroundTruth:
    """Evaluation-only truth: never feed this to the app's control loop.

    Attributes:
        t: simulation time in seconds.
        position: tank frame NED position of the body origin, metres.
        attitude: roll, pitch, yaw in radians.
        nearest_wall: number (1..4, clockwise from the north wall) of the wall nearest to the
            vehicle.
        followed_wall: number of the wall the perpendicular sonar beam (paper angle 180°) hits.
        label: 0 wall, 1 corner: 1 when the most forward beam of the scanning sector hits a
            different wall than the perpendicular beam, i.e. the next wall is in view.
        wall_distance_m: perpendicular distance from the scanning sonar to the followed wall.
    """

    t: float
    position: tuple[float, float, float]
    attitude: tuple[float, float, float]
    nearest_wall: int
    followed_wall: int
    label: int
    wall_distance_m: float
