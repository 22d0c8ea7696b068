"""Shared loop of the drivers fed by autopilot telemetry (compass and depth over MAVLink)."""

from __future__ import annotations

import random
from typing import Any

from pydantic import Field

from rovapp.messages import MavlinkTelemetry
from rovapp.plugins import PluginContext
from rovapp.sensors.base import DeviceLostError, SupervisedConfig, SupervisedDriver
from rovapp.sensors.health import ReconnectConfig
from rovapp.sensors.mavlink_feed import TelemetryFeed
from rovapp.sensors.timing import wait_with_timeout

__all__ = ["TelemetryDriver", "TelemetryDriverConfig"]


class TelemetryDriverConfig(SupervisedConfig):
    """Settings every MAVLink-fed driver has."""

    timeout_s: float = Field(
        1.0, gt=0.0, le=60.0, description="longest silence of the wanted message, s"
    )
    max_missed: int = Field(
        3, ge=1, le=1000, description="consecutive silent timeouts before the source is 'lost'"
    )
    max_age_s: float = Field(
        0.5, gt=0.0, le=60.0, description="older messages (by their stamp) are rejected, s"
    )
    reconnect: ReconnectConfig = Field(
        default_factory=ReconnectConfig, description="backoff before re-subscribing"
    )


class TelemetryDriver(SupervisedDriver[TelemetryFeed]):
    """Base of the MAVLink-fed drivers: subclasses set :attr:`names` and :meth:`_handle`."""

    names: frozenset[str] = frozenset()

    def __init__(
        self,
        config: TelemetryDriverConfig,
        ctx: PluginContext,
        *,
        rng: random.Random | None = None,
    ) -> None:
        super().__init__(ctx, config, rng=rng)
        self._tconfig = config

    async def _open(self) -> TelemetryFeed:
        return await TelemetryFeed.open(self._bus, self.names, f"sensors.{self.name}")

    async def _close(self, resource: TelemetryFeed) -> None:
        await resource.aclose()

    async def _session(self, resource: TelemetryFeed) -> None:
        c = self._tconfig
        missed = 0
        while True:
            try:
                message = await wait_with_timeout(self._clock, resource.receive(), c.timeout_s)
            except TimeoutError:
                missed += 1
                self._health.timeout(f"no {'/'.join(sorted(self.names))} telemetry")
                if missed >= c.max_missed:
                    msg = f"no telemetry for {missed * c.timeout_s:.1f} s"
                    raise DeviceLostError(msg) from None
                continue
            missed = 0
            age = self._clock.now() - message.stamp
            if age > c.max_age_s:
                self._reject(f"{message.name} is {age:.2f} s old")
            else:
                self._handle(message)
            self._health.maybe_publish()

    def _handle(self, message: MavlinkTelemetry) -> None:  # pragma: no cover - abstract
        raise NotImplementedError

    @staticmethod
    def _field(message: MavlinkTelemetry, name: str) -> float | None:
        value: Any = message.fields.get(name)
        return float(value) if isinstance(value, int | float) else None
