"""The base class for behaviour plugins: lifecycle, fresh inputs, telemetry, the arbiter's error.

A behaviour is configured once (its constructor, which does no I/O), then switched active ⇄
inactive by the control loop on the arbiter's activations, and stepped once per control cycle.
:class:`Behaviour` does the bookkeeping every behaviour needs, so a plugin writes only
:meth:`Behaviour.compute` (and, if it keeps state, :meth:`Behaviour.reset`)::

    class Surface(Behaviour[SurfaceConfig]):
        Config = SurfaceConfig
        dofs = frozenset({Dof.HEAVE})

        def __init__(self, config: SurfaceConfig, ctx: PluginContext) -> None:
            super().__init__(config, ctx)
            self.battery = self.telemetry("SYS_STATUS")

        def compute(self, now: float) -> BehaviourCommand | None:
            volts = self.battery.value("voltage_battery", now, self.config.max_age_s)
            ...

The built-in behaviours (heading, depth, edge, cruise, contour) are written on it too
(:class:`rovapp.behaviours.base.BehaviourBase` adds their controllers).
"""

from __future__ import annotations

from typing import Any, ClassVar, Generic, TypeVar

from pydantic import BaseModel

from rovapp.bus import LatestValue, Topic
from rovapp.messages import BehaviourCommand, Dof
from rovapp.plugins import Lifecycle, PluginContext
from rovapp.sdk.telemetry import TelemetryReader

__all__ = ["Behaviour"]

C = TypeVar("C", bound=BaseModel)
T = TypeVar("T")


class Behaviour(Generic[C]):
    """Base of a behaviour plugin.

    Subclasses set ``Config`` (a :class:`~rovapp.models.StrictModel`) and ``dofs``, and
    implement :meth:`compute`.

    Args:
        config: the validated ``[behaviours.<name>]`` table.
        ctx: the plugin context (name, bus, clock, log, services).

    Attributes:
        name: the instance's name (its config key), also the commands' ``behaviour``.
        config: the validated config.
        error: the value the arbiter reads when a rule-base input names this behaviour as its
            ``source`` (``None``: unknown, half of each term). Set it in :meth:`compute`;
            :meth:`reset` clears it.
    """

    Config: ClassVar[type[BaseModel]]
    dofs: ClassVar[frozenset[Dof]] = frozenset()
    #: Autopilot messages this behaviour reads (:meth:`telemetry`): the vehicle link decodes
    #: and fans them out even when ``[vehicle] telemetry`` leaves them out.
    telemetry_read: ClassVar[tuple[str, ...]] = ()

    def __init__(self, config: C, ctx: PluginContext) -> None:
        self.name = ctx.name
        self.config = config
        self.ctx = ctx
        self.bus = ctx.bus
        self.clock = ctx.clock
        self.log: Any = ctx.log
        self.error: float | None = None
        self._state = Lifecycle.CONFIGURED

    # -- lifecycle ------------------------------------------------------------------------------
    @property
    def state(self) -> Lifecycle:
        """Current lifecycle state."""
        return self._state

    def activate(self) -> None:
        """Enter the active state (idempotent)."""
        if self._state is not Lifecycle.ACTIVE:
            self._state = Lifecycle.ACTIVE

    def deactivate(self) -> None:
        """Enter the inactive state (idempotent); :meth:`reset` forgets the internal state."""
        if self._state is not Lifecycle.INACTIVE:
            self._state = Lifecycle.INACTIVE
            self.reset()

    def reset(self) -> None:
        """Forget internal state (controllers, state machines, ``error``).

        Called on deactivation and, by default, whenever :meth:`compute` is starved. Override
        it to add yours, and call ``super().reset()``.
        """
        self.error = None

    def step(self, now: float) -> BehaviourCommand | None:
        """This cycle's command, or ``None`` when inactive or starved (never from old data)."""
        if self._state is not Lifecycle.ACTIVE:
            return None
        command = self.compute(now)
        if command is None:
            self.starved(now)
        return command

    def compute(self, now: float) -> BehaviourCommand | None:  # pragma: no cover - abstract
        """The command for ``now`` from fresh inputs, or ``None`` when they are not fresh.

        Return ``self.command(stamp, {})`` (an empty command) to stay alive without moving
        anything. Runs on the event loop once per control cycle: keep it quick.
        """
        raise NotImplementedError

    def starved(self, now: float) -> None:
        """What happens when :meth:`compute` returned ``None``: by default :meth:`reset`.

        Override to keep state through a short outage (e.g. keep ``error`` saying an
        avoidance is in progress), but never to emit a command from old data.
        """
        self.reset()

    # -- helpers --------------------------------------------------------------------------------
    def command(self, stamp: float, dofs: dict[Dof, float]) -> BehaviourCommand:
        """A command of this behaviour (``stamp``: the measurement it was computed from)."""
        return BehaviourCommand(stamp, self.name, dofs)

    def latest(self, topic: Topic[T]) -> LatestValue[T]:
        """A latest-value subscription to ``topic`` (subscribe in the constructor)."""
        return self.bus.latest(topic, f"behaviours.{self.name}")

    def fresh(self, topic: Topic[T], sub: LatestValue[T], now: float, max_age_s: float) -> T | None:
        """The newest message of ``sub`` if it was *measured* within ``max_age_s`` of ``now``.

        Both the topic's age on the bus and the message's own ``stamp`` must be young: a
        driver that republishes an old measurement is caught by the stamp.
        """
        if self.bus.is_stale(topic, max_age_s):
            return None
        message = sub.peek()
        if message is None:
            return None
        stamp = float(getattr(message, "stamp", now))
        return message if now - stamp <= max_age_s else None

    def telemetry(self, message: str) -> TelemetryReader:
        """A reader of one autopilot message (``SYS_STATUS``, ``BATTERY_STATUS``, ...).

        List the name in ``telemetry_read`` too, so the vehicle link decodes it.
        """
        return TelemetryReader(self.bus, f"behaviours.{self.name}", message)
