"""A plugin in the closed loop: the whole app against the simulator, in lockstep, in one call.

::

    from rovapp.testing import run_closed_loop

    async def test_surfaces_when_the_battery_runs_low() -> None:
        result = await run_closed_loop(
            "low-battery.toml",  # the plugin's overlay, over package:config.toml
            sets=["sim.battery.model=profile", "sim.battery.profile=[[0, 16.0], [60, 13.5]]"],
            max_sim_s=120.0,
        )
        assert result.summary["collisions"] == 0

The base is the shipped mission (``package:config.toml``, the repository's ``config.toml``);
``overlays`` are layered on it in order and ``sets`` last (:mod:`rovapp.config_layers`), then
the demo's seeded start pose and noise (``seed``) and, if given, the circuit ``direction``,
exactly as ``rovapp demo --config package:config.toml --config OVERLAY --seed N`` does. The run
is deterministic for its inputs. ``plugins`` registers behaviour classes that are not installed
(yet) under a name, for a test of a plugin under development.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from rovapp.config import LoadedConfig, parse_config
from rovapp.config_layers import ConfigSpec, merge_layers, read_layers
from rovapp.demo import variants
from rovapp.demo.lockstep import DemoResult, run_lockstep
from rovapp.plugins import PluginInfo, PluginKind, PluginRegistry

__all__ = ["BASE_CONFIG", "mission_config", "run_closed_loop"]

#: The shipped mission: the repository's config.toml, inside the package.
BASE_CONFIG = "package:config.toml"


def _registry(plugins: Mapping[str, type[Any]] | None) -> PluginRegistry:
    registry = PluginRegistry.discover()
    for name, factory in (plugins or {}).items():
        entry = f"{factory.__module__}:{factory.__qualname__}"
        registry.add(PluginInfo(PluginKind.BEHAVIOUR, name, "<not installed>", "0", entry, factory))
    return registry


def mission_config(
    *overlays: str | Path,
    sets: Sequence[str] = (),
    seed: int = 1,
    direction: str | None = None,
    base: str | Path | None = BASE_CONFIG,
    plugins: Mapping[str, type[Any]] | None = None,
) -> LoadedConfig:
    """The validated config of a closed-loop run (see the module docstring).

    Raises:
        ConfigError: a bad overlay or ``--set``, naming it, the key, the value and the rule.
    """
    files = tuple(Path(p) for p in ([base] if base is not None else []) + list(overlays))
    layered = merge_layers(read_layers(ConfigSpec(files, tuple(sets))))
    data = layered.data
    more = dict(variants.start_overrides(seed, data))
    if direction is not None:
        more |= variants.direction_overrides(direction, data)
    merged = variants.apply(data, more)
    return parse_config(merged, layered.main, _registry(plugins), source_of=layered.source_of)


async def run_closed_loop(
    *overlays: str | Path,
    sets: Sequence[str] = (),
    seed: int = 1,
    direction: str | None = None,
    max_sim_s: float = 600.0,
    base: str | Path | None = BASE_CONFIG,
    plugins: Mapping[str, type[Any]] | None = None,
    **options: Any,
) -> DemoResult:
    """Run the mission with ``overlays`` in lockstep; the demo's result (summary, trace, app).

    ``options`` go to :func:`rovapp.demo.lockstep.run_lockstep` (``on_step``, ``step_s``, ...).
    The run stops as on SIGTERM after ``max_sim_s`` simulated seconds, or when the mission ends.
    """
    loaded = mission_config(
        *overlays, sets=sets, seed=seed, direction=direction, base=base, plugins=plugins
    )
    return await run_lockstep(loaded, max_sim_s=max_sim_s, **options)
