"""The vehicle link and output stage: the only package that speaks MAVLink (with ``rovapp.sim``).

Public API: :class:`VehicleLink` (pymavlink backend on asyncio), :class:`OutputStage` (fixed-rate
RC override sender with watchdog), :class:`VehicleConfig`, the transports and the shipped fakes.
See ``docs/vehicle-link.md``.
"""

from __future__ import annotations

import importlib
from typing import Any

__all__ = [
    "CommandRejectedError",
    "CommandTimeoutError",
    "MavsdkLink",
    "OutputConfig",
    "OutputStage",
    "Transport",
    "VehicleConfig",
    "VehicleError",
    "VehicleLink",
    "VehicleLinkLostError",
    "command_to_channels",
    "make_output_stage",
    "memory_pair",
    "neutral_channels",
    "open_link",
    "open_transport",
]

# Imported lazily: `rovapp.config` needs only the config models, not pymavlink or MAVSDK.
_WHERE = {
    "CommandRejectedError": "rovapp.vehicle.errors",
    "CommandTimeoutError": "rovapp.vehicle.errors",
    "MavsdkLink": "rovapp.vehicle.mavsdk_backend",
    "OutputConfig": "rovapp.vehicle.config",
    "OutputStage": "rovapp.vehicle.output",
    "Transport": "rovapp.vehicle.transports",
    "VehicleConfig": "rovapp.vehicle.config",
    "VehicleError": "rovapp.vehicle.errors",
    "VehicleLink": "rovapp.vehicle.link",
    "VehicleLinkLostError": "rovapp.vehicle.errors",
    "command_to_channels": "rovapp.vehicle.output",
    "make_output_stage": "rovapp.vehicle.service",
    "memory_pair": "rovapp.vehicle.transports",
    "neutral_channels": "rovapp.vehicle.output",
    "open_link": "rovapp.vehicle.service",
    "open_transport": "rovapp.vehicle.transports",
}


def __getattr__(name: str) -> Any:
    if name in _WHERE:
        return getattr(importlib.import_module(_WHERE[name]), name)
    msg = f"module 'rovapp.vehicle' has no attribute {name!r}"
    raise AttributeError(msg)
