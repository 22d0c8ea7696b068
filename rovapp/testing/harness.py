"""Test a behaviour as it runs: a real bus on a virtual clock, messages in, commands out.

::

    from rovapp.testing import BehaviourHarness

    async def test_surfaces_on_low_voltage() -> None:
        h = BehaviourHarness(LowBatterySurface, {"low_v": 14.0})
        h.behaviour.activate()
        h.telemetry("SYS_STATUS", voltage_battery=13_800)  # MAVLink's units: mV
        command = await h.expect(0.05)  # fails the test on None
        assert command.command[Dof.HEAVE] < 0

Nothing sleeps: :meth:`BehaviourHarness.step` advances the :class:`~rovapp.clock.VirtualClock`
(every timer due in between fires in order) and steps the behaviour once, as the control loop
does each cycle.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any, Generic, TypeVar

from pydantic import BaseModel

from rovapp.bus import Bus, Topic
from rovapp.clock import VirtualClock
from rovapp.logs import get_logger
from rovapp.messages import (
    BehaviourCommand,
    DepthReading,
    HeadingReading,
    MavlinkTelemetry,
    RangeReading,
    Topics,
)
from rovapp.plugins import PluginContext, PluginKind, PluginRegistry

__all__ = ["BehaviourHarness", "advance_until"]

B = TypeVar("B")
T = TypeVar("T")


async def advance_until(
    clock: VirtualClock, done: Callable[[], bool], *, step: float = 0.05, limit: float = 30.0
) -> float:
    """Advance ``clock`` in ``step``s until ``done()``; returns the virtual time it took.

    Raises:
        AssertionError: ``done()`` still false after ``limit`` seconds of virtual time.
    """
    start = clock.now()
    while not done():
        if clock.now() - start > limit:
            raise AssertionError(f"condition not reached within {limit} s of virtual time")
        await clock.advance(step)
    return clock.now() - start


class BehaviourHarness(Generic[B]):
    """One behaviour on its own bus and clock, fed by hand.

    Args:
        plugin: the behaviour class.
        config: the ``[behaviours.<name>]`` keys (validated by the class's ``Config``), or
            an already built Config.
        entry_point: the plugin's name in the ``rovapp.behaviours`` entry points: checks that
            the installed package registers ``plugin`` under it, as its users will load it.
        name: the instance's name (its config key; default: ``entry_point``, else the class's
            name in lower case).

    Raises:
        AssertionError: ``entry_point`` is installed for another class.
        PluginError: ``entry_point`` is not installed (the message lists what is).
        ValidationError: ``config`` does not fit the class's ``Config``.
        services: ``ctx.services`` (e.g. ``{"mission": ...}``).

    Attributes:
        clock, bus: the virtual clock and the bus the behaviour sees.
        behaviour: the constructed behaviour (not yet active: call ``activate()``).
        commands: every non-``None`` command :meth:`step` returned, in order.
    """

    def __init__(
        self,
        plugin: type[B],
        config: Mapping[str, Any] | BaseModel | None = None,
        *,
        entry_point: str | None = None,
        name: str | None = None,
        services: Mapping[str, object] | None = None,
    ) -> None:
        if entry_point is not None:
            installed = PluginRegistry.discover().get(PluginKind.BEHAVIOUR, entry_point).factory
            assert installed is plugin, (
                f"entry point {entry_point!r} loads {installed}, not {plugin}"
            )
        default_name = entry_point or plugin.__name__.lower()
        factory: Any = plugin
        model: type[BaseModel] = factory.Config
        cfg = config if isinstance(config, BaseModel) else model.model_validate(config or {})
        self.clock = VirtualClock()
        self.bus = Bus(self.clock)
        self.name = name or default_name
        log = get_logger("behaviours").bind(plugin=self.name)
        self.ctx = PluginContext(self.name, self.bus, self.clock, log, dict(services or {}))
        self.behaviour: B = factory(cfg, self.ctx)
        self.commands: list[BehaviourCommand] = []

    @property
    def now(self) -> float:
        """The virtual time."""
        return self.clock.now()

    def publish(self, topic: Topic[T], message: T) -> T:
        """Publish ``message`` on ``topic`` now; returns it."""
        self.bus.publish(topic, message)
        return message

    def telemetry(self, message: str, **fields: float) -> MavlinkTelemetry:
        """Publish an autopilot message as the vehicle link would (MAVLink names and units)."""
        return self.publish(
            Topics.TELEMETRY,
            MavlinkTelemetry(self.now, message, {k: float(v) for k, v in fields.items()}),
        )

    def range(
        self, distance_m: float, confidence: float = 1.0, topic: Topic[RangeReading] = Topics.PING1D
    ) -> RangeReading:
        """Publish a Ping1D range (on ``topic``: a second Ping1D has its own)."""
        return self.publish(topic, RangeReading(self.now, distance_m, confidence, topic.name))

    def depth(self, depth_m: float, temperature_c: float = 15.0) -> DepthReading:
        """Publish a depth reading (fresh water, 101 325 Pa at the surface)."""
        pressure = 101_325.0 + 997.0 * 9.80665 * depth_m
        return self.publish(
            Topics.DEPTH, DepthReading(self.now, depth_m, pressure, temperature_c, "bar30")
        )

    def heading(self, heading_deg: float) -> HeadingReading:
        """Publish a compass heading (degrees, clockwise from north)."""
        return self.publish(
            Topics.HEADING, HeadingReading(self.now, heading_deg % 360.0, "compass")
        )

    async def advance(self, dt: float) -> float:
        """Move the clock ``dt`` seconds (timers due on the way fire in order); the new time."""
        await self.clock.advance(dt)
        return self.now

    async def expect(self, dt: float = 0.05) -> BehaviourCommand:
        """:meth:`step`, failing the test if the behaviour returned ``None`` (starved)."""
        command = await self.step(dt)
        assert command is not None, f"{self.name} returned None at t = {self.now:g} s"
        return command

    async def step(self, dt: float = 0.05) -> BehaviourCommand | None:
        """Advance ``dt``, then step the behaviour once, as one control cycle does."""
        now = await self.advance(dt)
        command: BehaviourCommand | None = self.behaviour.step(now)  # type: ignore[attr-defined]
        if command is not None:
            self.commands.append(command)
        return command
