"""Cell expansion: every combination of the axes (per arm), and the exact config of each cell.

A cell's config is the base config's merged data with the demo's variants applied in the order
``rovapp demo`` applies them (obstacle, start pose and seed, direction), then the controller and
noise variants of ``rovapp demo --compare``, the arm's overlays and values, and the keys of the
``[axes.keys]`` table last. So a cell of controller ``base``, noise 1 and direction ``config``
is exactly ``rovapp demo --seed N`` on the same config.
"""

from __future__ import annotations

import hashlib
import itertools
import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rovapp.config import read_toml
from rovapp.config_layers import ConfigSpec, Layer, Layered, load_layered, merge_layers
from rovapp.demo import variants
from rovapp.errors import ConfigError
from rovapp.packaged import resolve_path
from rovapp.sweep.spec import Arm, SweepSpec, resolve

__all__ = ["Base", "Cell", "cell_data", "expand", "load_base"]


@dataclass(frozen=True)
class Base:
    """The sweep's base config: validated once, merged from the spec's layers."""

    layered: Layered
    #: The config overlays of each arm, read once (name -> layers).
    arm_layers: Mapping[str, tuple[Layer, ...]]


@dataclass(frozen=True)
class Cell:
    """One run of the sweep: its parameters (table columns) and its config data."""

    params: Mapping[str, Any]
    data: Mapping[str, Any]
    cell_id: str


def load_base(spec_path: Path, spec: SweepSpec) -> Base:
    """Read and validate the base layers (``[sweep] base`` and ``set``) and the arms' overlays.

    Raises:
        ConfigError: naming the layer with the bad value (the base file, an overlay, a set).
    """
    files = tuple(resolve(spec_path, f) for f in spec.sweep.base)
    loaded = load_layered(ConfigSpec(files, tuple(spec.sweep.set)))
    arm_layers = {
        arm.name: tuple(
            Layer(str(p), read_toml(resolve_path(str(p))))
            for p in (resolve(spec_path, f) for f in arm.config)
        )
        for arm in spec.arms
    }
    return Base(loaded.layered, arm_layers)


def _axis_values(spec: SweepSpec) -> dict[str, list[Any]]:
    axes = spec.axes
    values: dict[str, list[Any]] = {
        "controller": list(axes.controller),
        "noise": list(axes.noise),
        "direction": list(axes.direction),
        "obstacle": list(axes.obstacle),
    }
    for key, given in axes.keys.items():
        values[key] = list(given) if isinstance(given, list) else given.values()
    values["seed"] = axes.seeds()  # last: a table sorted by cell reads seed by seed
    return values


def expand(spec: SweepSpec, base: Base, *, spec_file: str = "<spec>") -> list[Cell]:
    """Every cell of ``spec``: the arms (or one unnamed arm) crossed with the product of the axes.

    Raises:
        ConfigError: an arm names a controller while the ``controller`` axis has kinds too.
    """
    values = _axis_values(spec)
    if any(a.controller != "base" for a in spec.arms) and values["controller"] != ["base"]:
        raise ConfigError(
            spec_file,
            "axes.controller: set the controller in the arms or on the axis, not both",
        )
    arms: Sequence[Arm | None] = spec.arms or [None]
    digest = _digest({"base": base.layered.data, "max_sim_s": spec.sweep.max_sim_s})
    cells = []
    for arm in arms:
        layers = base.arm_layers.get(arm.name, ()) if arm is not None else ()
        # The overlays as the spec names them (relative to the spec file), not as the path
        # they were read from: the same spec run from another directory keeps its cell ids.
        named = arm.config if arm is not None else []
        arm_digest = _digest(
            [[n, la.data] for n, la in zip(named, layers, strict=True)] + [arm.set if arm else {}]
        )
        for combo in itertools.product(*values.values()):
            params = dict(zip(values, combo, strict=True))
            if arm is not None:
                params = {"arm": arm.name} | params
                if arm.controller != "base":
                    params["controller"] = arm.controller
            data = cell_data(base.layered.data, params, arm, layers)
            ident = _digest([digest, arm_digest, params])[:16]
            cells.append(Cell(params, data, ident))
    return cells


def cell_data(
    base: Mapping[str, Any],
    params: Mapping[str, Any],
    arm: Arm | None = None,
    overlays: Sequence[Layer] = (),
) -> dict[str, Any]:
    """The raw config data of one cell (see the module docstring for the order)."""
    data = dict(base)
    if params.get("obstacle", False):
        data = variants.apply(data, variants.obstacle_overrides(data))
    more = variants.start_overrides(int(params["seed"]), data)
    direction = params.get("direction", "config")
    if direction != "config":
        more |= variants.direction_overrides(direction, data)
    controller = params.get("controller", "base")
    if controller != "base":
        more |= variants.controller_overrides(controller, data)
    noise = float(params.get("noise", 1.0))
    if noise != 1.0:
        more |= variants.noise_overrides(noise, data)
    data = variants.apply(data, more)
    if overlays:
        # the arm's overlay files merge like --config overlays: tables key by key
        data = merge_layers([Layer("<cell>", data), *overlays]).data
    if arm is not None and arm.set:
        data = variants.apply(data, arm.set)
    keys = {k: v for k, v in params.items() if "." in k}
    data = variants.apply(data, keys)
    app = data.setdefault("app", {})
    app["log_level"] = app.get("log_level", "warning")
    return data


def _digest(value: Any) -> str:
    text = json.dumps(value, sort_keys=True, separators=(",", ":"), default=repr)
    return hashlib.sha256(text.encode()).hexdigest()
