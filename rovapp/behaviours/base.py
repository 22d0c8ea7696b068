"""The built-in behaviours' base: the plugin SDK's :class:`~rovapp.sdk.Behaviour` plus controllers.

A behaviour is configured once (constructor), then toggled active ⇄ inactive by the control
loop on the arbiter's activations. :meth:`~rovapp.sdk.Behaviour.step` returns ``None`` when
inactive and when :meth:`compute` finds its inputs stale or invalid — it never emits a command
built from old data. Deactivating (and starving) resets the controllers so a re-activated
behaviour starts clean. This class adds what the built-ins share beyond the SDK: the fuzzy or
PID controllers stepped once per measurement, and the mission references.
"""

from __future__ import annotations

from typing import Any, ClassVar

from rovapp.behaviours.references import MissionReferences
from rovapp.errors import PluginError
from rovapp.fuzzy.controllers import Controller
from rovapp.plugins import Lifecycle, PluginContext
from rovapp.sdk.behaviour import Behaviour

__all__ = ["BehaviourBase"]


class BehaviourBase(Behaviour[Any]):
    """Base of the built-in behaviours: the SDK's lifecycle and inputs, plus controllers.

    Subclasses set ``Config``, ``dofs``, build their controllers in ``__init__`` (appending
    them to ``_controllers``) and implement :meth:`compute`.

    Attributes:
        error: the controlled error of the last computed step (``None`` if none): the
            arbiter's input (yaw error in degrees, depth error in metres, ...).
    """

    #: Whether the behaviour needs ``ctx.services["mission"]``.
    needs_mission: ClassVar[bool] = True

    def __init__(self, config: Any, ctx: PluginContext) -> None:
        super().__init__(config, ctx)
        self._last_step: float | None = None
        self._held: float | None = None
        self._controllers: list[Controller] = []
        mission = ctx.services.get("mission")
        if self.needs_mission and not isinstance(mission, MissionReferences):
            raise PluginError(ctx.name, 'needs ctx.services["mission"] (MissionReferences)')
        self._mission: MissionReferences | None = mission if self.needs_mission else None  # type: ignore[assignment]

    @property
    def mission(self) -> MissionReferences:
        """The mission references (present by construction when ``needs_mission``)."""
        assert self._mission is not None
        return self._mission

    def activate(self) -> None:
        """Enter the active state (idempotent); the next measurement starts a fresh dt."""
        if self.state is not Lifecycle.ACTIVE:
            super().activate()
            self._last_step = None
            self._held = None

    def reset(self) -> None:
        """Reset the controllers and forget the held output (starved or deactivated).

        Starved: forget controller memory, so stale Δe or u(k−1) cannot leak into the first
        step after the inputs come back.
        """
        super().reset()
        for controller in self._controllers:
            controller.reset()
        self._last_step = None
        self._held = None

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
