"""Builds :class:`~rovapp.app.AppParts` from a validated config (constructors only, no I/O)."""

from __future__ import annotations

from collections.abc import Mapping

from rovapp.app import AppParts, build_plugins
from rovapp.bus import Bus
from rovapp.clock import Clock
from rovapp.config import LoadedConfig

__all__ = ["build_parts"]


def build_parts(
    config: LoadedConfig,
    bus: Bus,
    clock: Clock,
    services: Mapping[str, object] | None = None,
) -> AppParts:
    """Construct every component the config asks for.

    Args:
        config: the validated configuration.
        bus: the shared bus.
        clock: the shared clock.
        services: extra named objects handed to plugins (e.g. in-memory transports in lockstep).
    """
    shared: dict[str, object] = dict(services or {})
    sensors = build_plugins(config.sensors, bus, clock, shared, "sensor")
    behaviours = build_plugins(config.behaviours, bus, clock, shared, "behaviour")
    return AppParts(sensors=sensors, behaviours=behaviours)
