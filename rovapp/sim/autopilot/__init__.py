"""ArduSub-like MAVLink autopilot emulator: a sans-I/O, clock-driven state machine."""

from __future__ import annotations

from rovapp.sim.autopilot.constants import MODE_NAMES, Mode
from rovapp.sim.autopilot.emulator import ArduSubEmulator
from rovapp.sim.autopilot.mixer import FACTORS, mix
from rovapp.sim.autopilot.plant import Plant
from rovapp.sim.autopilot.rc import RcInput, manual_control_to_channels

__all__ = [
    "FACTORS",
    "MODE_NAMES",
    "ArduSubEmulator",
    "Mode",
    "Plant",
    "RcInput",
    "manual_control_to_channels",
    "mix",
]
