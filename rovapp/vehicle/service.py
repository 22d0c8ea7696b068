"""Composition helpers: the link and output stage a ``[vehicle]`` section asks for.

Typical use (``rovapp run`` / ``rovapp demo``)::

    async with open_link(config.vehicle, bus, clock) as link:
        await link.arm()
        stage = make_output_stage(link, bus, clock, config.vehicle)
        async with asyncio.TaskGroup() as tg:
            tg.create_task(stage.run(), name="vehicle.output")
            ...  # behaviours, arbiter, mission

The output stage runs inside the link's ``async with``: on shutdown its neutral frames and the
disarm go out while the link can still hear the ACK.
"""

from __future__ import annotations

from typing import Any

from rovapp.bus import Bus
from rovapp.clock import Clock
from rovapp.vehicle.config import VehicleConfig
from rovapp.vehicle.link import VehicleLink
from rovapp.vehicle.mavsdk_backend import MavsdkLink
from rovapp.vehicle.output import OutputMode, OutputStage, OutputWriter, RcOverrideWriter
from rovapp.vehicle.thrusters import MotorTestWriter
from rovapp.vehicle.transports import Transport

__all__ = ["make_output_stage", "open_link"]


def open_link(
    config: VehicleConfig,
    bus: Bus,
    clock: Clock,
    *,
    transport: Transport | None = None,
    log: Any = None,
) -> VehicleLink | MavsdkLink:
    """The link of the configured backend (not yet entered: use ``async with``).

    Raises:
        ValueError: ``transport`` given with the MAVSDK backend (MAVSDK opens its own).
    """
    if config.backend == "mavsdk":
        if transport is not None:
            raise ValueError("the MAVSDK backend opens its own connection; no transport=")
        return MavsdkLink(config, bus, clock, log=log)
    return VehicleLink(config, bus, clock, transport=transport, log=log)


def make_output_stage(
    link: VehicleLink | MavsdkLink,
    bus: Bus,
    clock: Clock,
    config: VehicleConfig,
    *,
    log: Any = None,
    mode: OutputMode = OutputMode.DRIVE,
) -> OutputStage:
    """The output stage with the writer the config selects (RC override or motor test).

    Both backends take the same writers: the MAVSDK link carries the same frames.
    """
    writer: OutputWriter
    if config.direct_thrusters:
        writer = MotorTestWriter(link, config.output, config.thrusters)
    else:
        writer = RcOverrideWriter(link, config.output)
    return OutputStage(link, bus, clock, config.output, writer=writer, log=log, mode=mode)
