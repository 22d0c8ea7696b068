"""The part of the simulation the autopilot reads and drives (structural: ``Simulation`` fits)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol

from rovapp.sim.battery import BatteryStatus
from rovapp.sim.state import Bar30Reading, GroundTruth, VehicleState

__all__ = ["Plant"]


class Plant(Protocol):
    """Sensors the flight controller owns, the truth for sim-only telemetry, the thrusters."""

    @property
    def state(self) -> VehicleState:
        """The vehicle's current kinematic state (the AHRS/EKF is taken as ideal)."""
        ...

    @property
    def battery_voltage(self) -> float:
        """Battery voltage in volts."""
        ...

    def battery_status(self) -> BatteryStatus:
        """The battery as a power sense module reads it."""
        ...

    def set_motor_pwm(self, pwm: Sequence[float]) -> None:
        """Command the six thrusters (µs, ArduSub motor order 1..6)."""
        ...

    def bar30(self) -> Bar30Reading:
        """Read the external pressure sensor."""
        ...

    def compass(self) -> float:
        """Read the compass heading in degrees."""
        ...

    def truth(self) -> GroundTruth:
        """Evaluation-only ground truth."""
        ...
