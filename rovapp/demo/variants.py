"""Variants of the demo as overrides of the raw config data (applied before validation).

Working on the TOML data rather than on built models keeps every variant a config a user could
write, validated by the same models, with the same error messages.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Mapping
from typing import Any

from rovapp.demo.lockstep import random_start
from rovapp.sim.config import SimConfig

__all__ = [
    "CONTROLLER_KINDS",
    "NOISE_LEVELS",
    "apply",
    "controller_overrides",
    "direction_overrides",
    "noise_overrides",
    "start_overrides",
]

#: Sensor-noise multipliers of ``rovapp demo --compare`` (default, 3×, 6×).
NOISE_LEVELS: dict[str, float] = {"default": 1.0, "3x": 3.0, "6x": 6.0}
CONTROLLER_KINDS = ("it2", "t1", "pid")
_CONTROL_DT = 0.05  # the default control period the linearised gains assume


def apply(data: Mapping[str, Any], overrides: Mapping[str, Any]) -> dict[str, Any]:
    """A deep copy of ``data`` with ``overrides`` (dotted keys) set."""
    out = copy.deepcopy(dict(data))
    for dotted, value in overrides.items():
        node = out
        *parents, leaf = dotted.split(".")
        for part in parents:
            node = node.setdefault(part, {})
        node[leaf] = value
    return out


def _sim(data: Mapping[str, Any]) -> SimConfig:
    table = {k: v for k, v in dict(data.get("sim", {})).items() if k != "endpoints"}
    return SimConfig.model_validate(table)


def direction_overrides(direction: str, data: Mapping[str, Any]) -> dict[str, Any]:
    """Circuit direction, with the wall-side sensors mounted on the matching side."""
    sim = _sim(data)
    port = direction == "1-2-3-4"
    x, y, z = sim.sensors.ping1d.position_m
    return {
        "mission.direction": direction,
        "sim.sensors.ping1d.yaw_deg": -90.0 if port else 90.0,
        "sim.sensors.ping1d.position_m": [x, -abs(y) if port else abs(y), z],
        "sim.sensors.ping360.sector_side": "port" if port else "starboard",
        "sensors.sonar.sector_side": "port" if port else "starboard",
    }


def start_overrides(seed: int, data: Mapping[str, Any]) -> dict[str, Any]:
    """A seeded random start pose, and the same seed for every noise stream."""
    tank = _sim(data).tank
    pose = random_start(seed, tank.length_x_m, tank.width_y_m)
    return {"sim.start": pose.model_dump(), "sim.seed": seed}


def noise_overrides(level: float, data: Mapping[str, Any]) -> dict[str, Any]:
    """Every sensor model's noise scaled by ``level`` (the sonar's noise floor by 10·log10)."""
    s = _sim(data).sensors
    return {
        "sim.sensors.ping1d.noise_fraction": s.ping1d.noise_fraction * level,
        "sim.sensors.compass.noise_rms_deg": s.compass.noise_rms_deg * level,
        "sim.sensors.bar30.noise_std_pa": s.bar30.noise_std_pa * level,
        "sim.sensors.ping360.noise_floor_db": s.ping360.noise_floor_db + 10 * math.log10(level),
    }


def controller_overrides(kind: str, data: Mapping[str, Any]) -> dict[str, Any]:
    """The heading, depth and edge controllers of one kind, at the IT2 controllers' gains.

    T1 uses the same G_e, G_Δe, G_U; the PID the IT2 controller's linearisation at the origin
    (kp = G_U·G_Δe/2, ki = G_U·G_e/(2·dt), or kp = G_U·G_e/2, kd = G_U·G_Δe·dt/2 for a
    positional controller). The gains are *not* retuned per kind: the comparison is of the
    controller structure, at equal linear gain.
    """
    if kind not in CONTROLLER_KINDS:
        raise ValueError(f"controller kind must be one of {CONTROLLER_KINDS}, got {kind!r}")
    out: dict[str, Any] = {}
    for name in ("heading", "depth", "edge"):
        c = dict(data.get("behaviours", {}).get(name, {}).get("controller", {}))
        ge, gde, gu = float(c["ge"]), float(c["gde"]), float(c["gu"])
        mode = c.get("output_mode", "incremental")
        if kind == "it2":
            continue
        if kind == "t1":
            spec: dict[str, Any] = {"kind": "t1_fpd", "ge": ge, "gde": gde, "gu": gu}
            spec["output_mode"] = mode
        elif mode == "positional":
            spec = {"kind": "pid", "kp": gu * ge / 2, "kd": gu * gde * _CONTROL_DT / 2}
        else:
            spec = {"kind": "pid", "kp": gu * gde / 2, "ki": gu * ge / (2 * _CONTROL_DT)}
        out[f"behaviours.{name}.controller"] = spec
    return out
