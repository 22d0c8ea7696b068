"""The supervision loop every driver shares: open, run a session, on loss back off and reopen.

A driver subclass provides three coroutines — :meth:`SupervisedDriver._open` (get the device
resource), :meth:`SupervisedDriver._session` (read until the device is lost) and
:meth:`SupervisedDriver._close` — and publishes through :meth:`SupervisedDriver._publish`, which
also feeds health, sets ``ready`` on the first valid reading and resets the backoff. The loop
never ends on a device fault; only cancellation (or a programming error) ends it.
"""

from __future__ import annotations

import asyncio
import random
from typing import Any, Generic, TypeVar

from pydantic import Field

from rovapp.bus import Topic
from rovapp.messages import SensorHealth, SensorState
from rovapp.models import StrictModel
from rovapp.plugins import PluginContext
from rovapp.sensors.health import Backoff, HealthTracker, ReconnectConfig
from rovapp.sensors.links import LinkClosedError

__all__ = ["JITTER_SEED_SERVICE", "DeviceLostError", "SupervisedConfig", "SupervisedDriver"]

#: ``ctx.services`` key of a seed for the reconnect jitter. Lockstep runs set it from the run's
#: seed: an unseeded jitter put a reconnect at a different virtual instant in each run, and a
#: seeded run must be the same bit for bit. Unset on the vehicle, where each driver draws its own.
JITTER_SEED_SERVICE = "sensors.jitter_seed"

R = TypeVar("R")
M = TypeVar("M")


class DeviceLostError(Exception):
    """The device stopped answering (too many timeouts); the driver reconnects."""


class SupervisedConfig(StrictModel):
    """The keys every supervised driver's config has: health reporting and reconnection."""

    health_period_s: float = Field(1.0, gt=0.0, le=60.0, description="health record period, s")
    reconnect: ReconnectConfig = Field(
        default_factory=ReconnectConfig, description="backoff after a loss"
    )


class SupervisedDriver(Generic[R]):
    """Base of the built-in drivers.

    Args:
        ctx: the plugin context (bus, clock, log, services).
        config: the driver's config (its backoff policy and health record period).
        rng: jitter source of the backoff (seed in tests); by default seeded from
            ``ctx.services[JITTER_SEED_SERVICE]`` and the instance's name where that is set.
    """

    def __init__(
        self,
        ctx: PluginContext,
        config: SupervisedConfig,
        *,
        rng: random.Random | None = None,
    ) -> None:
        self.name = ctx.name
        self._ctx = ctx
        self._bus = ctx.bus
        self._clock = ctx.clock
        self._log: Any = ctx.log
        seed = ctx.services.get(JITTER_SEED_SERVICE)
        if rng is None and seed is not None:
            rng = random.Random(f"{seed}:{ctx.name}")  # str seeds: the same in every process
        self._backoff = Backoff(config.reconnect, rng)
        self._health = HealthTracker(ctx.name, ctx.bus, ctx.clock, period_s=config.health_period_s)
        self._ready: asyncio.Event | None = None

    def health(self) -> SensorHealth:
        """The driver's current health record."""
        return self._health.record()

    async def run(self, ready: asyncio.Event) -> None:
        """Run until cancelled; ``ready`` is set on the first valid reading."""
        self._ready = ready
        try:
            while True:
                await self._attempt()
                delay = self._backoff.next_delay()
                self._log.info("sensor.reconnect_wait", sensor=self.name, delay_s=round(delay, 3))
                await self._clock.sleep(delay)
                self._health.reconnects += 1
        finally:
            self._health.stopped()

    async def _attempt(self) -> None:
        try:
            resource = await self._open()
        except (LinkClosedError, OSError) as exc:
            self._lost(f"cannot open: {exc}")
            return
        try:
            await self._session(resource)
        except (LinkClosedError, OSError, DeviceLostError) as exc:
            self._lost(str(exc) or type(exc).__name__)
        finally:
            await self._close(resource)

    def _lost(self, why: str) -> None:
        if self._health.state is not SensorState.LOST:
            self._log.warning("sensor.lost", sensor=self.name, reason=why)
        self._health.lost(why)

    def _publish(self, topic: Topic[M], message: M, stamp: float) -> None:
        """Publish a *validated* reading measured at ``stamp``."""
        self._bus.publish(topic, message)
        self._health.valid(stamp)
        self._backoff.reset()
        if self._ready is not None and not self._ready.is_set():
            self._ready.set()

    def _reject(self, why: str) -> None:
        """Drop an invalid value: counted, logged at debug level, never published.

        The device answered, so the driver is ready: readiness means "the device talks"; whether
        what it says is plausible is for the START checks (the supervisor's sensor watches). Out
        of water on the bench a sonar reads nonsense, and the service must still come up.
        """
        self._log.debug("sensor.rejected", sensor=self.name, reason=why)
        self._health.reject(why)
        if self._ready is not None and not self._ready.is_set():
            self._ready.set()

    async def _open(self) -> R:  # pragma: no cover - abstract
        raise NotImplementedError

    async def _session(self, resource: R) -> None:  # pragma: no cover - abstract
        raise NotImplementedError

    async def _close(self, resource: R) -> None:  # pragma: no cover - abstract
        raise NotImplementedError
