"""Variants of the demo as overrides of the raw config data (applied before validation).

Working on the TOML data rather than on built models keeps every variant a config a user could
write, validated by the same models, with the same error messages.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Mapping
from typing import Any

from rovapp.arbiter import ArbiterConfig
from rovapp.demo.lockstep import random_start
from rovapp.sim.config import SimConfig

__all__ = [
    "CONTROLLER_KINDS",
    "NOISE_LEVELS",
    "apply",
    "controller_overrides",
    "direction_overrides",
    "noise_overrides",
    "obstacle_overrides",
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
    # the [sim] keys that are not the physics' own ([sim.endpoints], who flies it)
    table = {
        k: v
        for k, v in dict(data.get("sim", {})).items()
        if k not in ("endpoints", "autopilot", "sitl")
    }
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


#: The obstacle variant's tank: wall 1 (x = length) and wall 3 stretched to 5 m, because on
#: the paper's 2.5 m walls the path between two corners (≈0.9 m at d_w = 0.65 m) is shorter than
#: vehicle + obstacle + the forward Ping1D's 0.5 m blind zone: nothing could be passed there.
OBSTACLE_TANK_WIDTH_M = 5.0
#: The box on wall 1's path: 0.2 m along the path, 0.5 m across it, from the floor up to
#: 1.6 m depth, so the 2 m circuits must climb over it and the 0.4 m ones pass well above.
OBSTACLE_TOP_M = 1.6


def obstacle_overrides(data: Mapping[str, Any], *, avoid: bool = True) -> dict[str, Any]:
    """The obstacle variant (the paper's Fig. 8b): a box on the 2 m path, the forward Ping1D on.

    Sets the simulated tank, box and forward Ping1D model (``sim.sensors.ping1d_forward``,
    served on ``sim.endpoints.ping1d_forward_port``), a second Ping1D driver
    ``[sensors.ping1d_forward]`` publishing on ``sensors.ping1d_forward``, the
    ``[behaviours.obstacle]`` table of the ``obstacle_avoidance`` plugin
    (plugins/rovapp-obstacle-avoidance), and the rule base of ``data`` unchanged but for an
    ``obstacle`` input and one override rule (``[[arbiter.extra_rules.obstacle]]``): obstacle
    near switches the depth and cruise behaviours off, so the plugin owns heave and surge (the
    table's rules do not name the new input, so they hold whatever it is). The plugin is named
    by no rule: it keeps ``unruled_activation`` and watches all the time.

    Args:
        data: the raw config data the overrides will be applied to.
        avoid: False for the same world (tank, box, forward Ping1D model) with the unchanged
            navigation — no forward driver, no plugin, the default rule base: the baseline
            that shows what the plugin changes.

    Returns:
        Dotted overrides for :func:`apply`.
    """
    sim = _sim(data)
    tank = sim.tank
    ep = dict(dict(data.get("sim", {})).get("endpoints", {}))
    host = str(ep.get("bind_address", "127.0.0.1"))
    port = int(ep.get("ping1d_forward_port", 9091))
    mission = dict(data.get("mission", {}))
    d_w = float(dict(mission.get("wall_distance_m", {})).get("1", 0.65))
    # Wall 1 is x = length; the Ping1D (port, 0.17 m off the centre line) holds d_w from it.
    path_x = tank.length_x_m - d_w - abs(sim.sensors.ping1d.position_m[1])
    box = {
        "kind": "box",
        "center_m": [path_x, OBSTACLE_TANK_WIDTH_M / 2, (OBSTACLE_TOP_M + tank.depth_m) / 2],
        "size_m": [0.5, 0.2, tank.depth_m - OBSTACLE_TOP_M],
    }
    world: dict[str, Any] = {
        "sim.tank.width_y_m": OBSTACLE_TANK_WIDTH_M,
        "sim.tank.obstacles": [box],
        "sim.sensors.ping1d_forward.enabled": True,
        "sim.endpoints.ping1d_forward_port": port,
    }
    if not avoid:
        return world
    driver = dict(dict(data.get("sensors", {})).get("ping1d", {}))
    driver.update(
        {
            "plugin": "ping1d",
            "enabled": True,
            "connect": f"udp:{host}:{port}",
            "topic": "sensors.ping1d_forward",
        }
    )
    arbiter = ArbiterConfig.model_validate(dict(data.get("arbiter", {})))
    inputs = {name: spec.model_dump(mode="json") for name, spec in arbiter.inputs.items()}
    inputs["obstacle"] = {
        "source": "obstacle",
        "terms": ["clear", "near"],
        "start": 0.3,
        "full": 0.7,
        "absolute": True,
    }
    # the override, as a plugin's overlay adds it: its own group, the table left alone
    override = {"if": {"obstacle": "near"}, "then": {"depth": 0.0, "cruise": 0.0}, "priority": 1}
    return {
        **world,
        "sensors.ping1d_forward": driver,
        "behaviours.obstacle": {"plugin": "obstacle_avoidance", "enabled": True},
        "arbiter.inputs": inputs,
        "arbiter.extra_rules.obstacle": [override],
    }
