"""Simulator of the paper's tank and BlueROV2: physics, sensor models, data-set generation.

The public entry point is :class:`rovapp.sim.engine.Simulation` built from a
:class:`rovapp.sim.config.SimConfig`; see ``docs/simulator.md`` for frames and conventions.
Names are imported lazily so that reading the config models (``rovapp.sim.config``) does not
pull in the physics and numpy.
"""

from __future__ import annotations

import importlib
from typing import Any

__all__ = [
    "Bar30Reading",
    "GroundTruth",
    "Ping1DReading",
    "SimConfig",
    "Simulation",
    "StartPose",
    "VehicleState",
]

_WHERE = {
    "SimConfig": "rovapp.sim.config",
    "StartPose": "rovapp.sim.config",
    "Simulation": "rovapp.sim.engine",
    "Bar30Reading": "rovapp.sim.state",
    "GroundTruth": "rovapp.sim.state",
    "Ping1DReading": "rovapp.sim.state",
    "VehicleState": "rovapp.sim.state",
}


def __getattr__(name: str) -> Any:
    if name in _WHERE:
        return getattr(importlib.import_module(_WHERE[name]), name)
    msg = f"module 'rovapp.sim' has no attribute {name!r}"
    raise AttributeError(msg)
