"""Failsafes: one policy (``[safety]``), a supervisor service, and the output gate it drives.

Imports are lazy: :mod:`rovapp.config` and :mod:`rovapp.vehicle.link` need only the policy and
the signing helpers, while the gate and the supervisor import the vehicle package themselves.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from rovapp.safety.config import FaultRule, Reaction, SafetyConfig, SensorWatchConfig
    from rovapp.safety.gate import GateMode, SafetyGate
    from rovapp.safety.supervisor import SafetySupervisor

__all__ = [
    "FaultRule",
    "GateMode",
    "Reaction",
    "SafetyConfig",
    "SafetyGate",
    "SafetySupervisor",
    "SensorWatchConfig",
]

_WHERE = {
    "FaultRule": "config",
    "Reaction": "config",
    "SafetyConfig": "config",
    "SensorWatchConfig": "config",
    "GateMode": "gate",
    "SafetyGate": "gate",
    "SafetySupervisor": "supervisor",
}


def __getattr__(name: str) -> Any:
    module = _WHERE.get(name)
    if module is None:
        raise AttributeError(f"module 'rovapp.safety' has no attribute {name!r}")
    return getattr(importlib.import_module(f"rovapp.safety.{module}"), name)
