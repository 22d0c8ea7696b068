"""Common lifecycle and input checks of the built-in behaviours.

A behaviour is configured once (constructor), then toggled active ⇄ inactive by the control
loop on the arbiter's activations. :meth:`BehaviourBase.step` returns ``None`` when inactive
and when :meth:`_compute` finds its inputs stale or invalid — it never emits a command built
from old data. Deactivating resets the controllers so a re-activated behaviour starts clean.
"""

from __future__ import annotations

from typing import Any, ClassVar, TypeVar

from pydantic import BaseModel

from rovapp.behaviours.references import MissionReferences
from rovapp.bus import LatestValue, Topic
from rovapp.errors import PluginError
from rovapp.fuzzy.controllers import Controller
from rovapp.messages import BehaviourCommand, Dof
from rovapp.plugins import Lifecycle, PluginContext

__all__ = ["BehaviourBase"]

T = TypeVar("T")


class BehaviourBase:
    """Base of the built-in behaviours: lifecycle, staleness checks, step timing.

    Subclasses set ``Config``, ``dofs``, build their controllers in ``__init__`` and implement
    :meth:`_compute`.

    Attributes:
        error: the controlled error of the last computed step (``None`` if none): the
            arbiter's input (yaw error in degrees, depth error in metres, ...).
    """

    Config: ClassVar[type[BaseModel]]
    dofs: frozenset[Dof] = frozenset()
    #: Whether the behaviour needs ``ctx.services["mission"]``.
    needs_mission: ClassVar[bool] = True

    def __init__(self, config: Any, ctx: PluginContext) -> None:
        self.name = ctx.name
        self.config = config
        self._ctx = ctx
        self._state = Lifecycle.CONFIGURED
        self._last_step: float | None = None
        self._held: float | None = None
        self._controllers: list[Controller] = []
        self.error: float | None = None
        mission = ctx.services.get("mission")
        if self.needs_mission and not isinstance(mission, MissionReferences):
            raise PluginError(ctx.name, 'needs ctx.services["mission"] (MissionReferences)')
        self._mission: MissionReferences | None = mission if self.needs_mission else None  # type: ignore[assignment]

    @property
    def mission(self) -> MissionReferences:
        """The mission references (present by construction when ``needs_mission``)."""
        assert self._mission is not None
        return self._mission

    @property
    def state(self) -> Lifecycle:
        """Current lifecycle state."""
        return self._state

    def activate(self) -> None:
        """Enter the active state (idempotent)."""
        if self._state is not Lifecycle.ACTIVE:
            self._state = Lifecycle.ACTIVE
            self._last_step = None
            self._held = None

    def deactivate(self) -> None:
        """Enter the inactive state (idempotent); controllers are reset."""
        if self._state is not Lifecycle.INACTIVE:
            self._state = Lifecycle.INACTIVE
            self._reset()

    def _reset(self) -> None:
        for controller in self._controllers:
            controller.reset()
        self._last_step = None
        self._held = None
        self.error = None

    def step(self, now: float) -> BehaviourCommand | None:
        """This cycle's command, or ``None`` when inactive or input-starved."""
        if self._state is not Lifecycle.ACTIVE:
            return None
        command = self._compute(now)
        if command is None:
            # Starved: forget controller memory, so stale Δe or u(k−1) cannot leak into the
            # first step after the inputs come back.
            self._reset()
        return command

    def _compute(self, now: float) -> BehaviourCommand | None:  # pragma: no cover - abstract
        raise NotImplementedError

    def _update(self, controller: Controller, error: float, stamp: float, nominal: float) -> float:
        """Step ``controller`` once per *measurement*; between measurements hold its output.

        The control loop usually runs faster than a sensor (20 Hz against a 10 Hz Ping1D);
        stepping on every cycle would feed the difference e(k) − e(k−1) as zero, then double,
        alternately. dt is the time between the measurements' stamps.
        """
        last = self._last_step
        if last is not None and stamp == last and self._held is not None:
            return self._held
        dt = nominal if last is None or stamp <= last else stamp - last
        self._last_step = stamp
        self._held = controller.update(error, dt)
        return self._held

    def _subscribe(self, topic: Topic[T]) -> LatestValue[T]:
        return self._ctx.bus.latest(topic, f"behaviours.{self.name}")

    def _fresh(
        self, topic: Topic[T], sub: LatestValue[T], now: float, max_age_s: float
    ) -> T | None:
        """The newest message of ``topic`` if it arrived and was measured within ``max_age_s``."""
        if self._ctx.bus.is_stale(topic, max_age_s):
            return None
        message = sub.peek()
        if message is None:
            return None
        stamp = float(getattr(message, "stamp", now))
        return message if now - stamp <= max_age_s else None
