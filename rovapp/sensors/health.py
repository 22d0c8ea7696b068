"""Driver health records and the reconnect policy (capped, jittered exponential backoff).

Every driver keeps one :class:`HealthTracker`: it counts what went wrong (bad checksums,
timeouts, reconnects, rejected values), derives a state and publishes a
:class:`~rovapp.messages.SensorHealth` on ``Topics.HEALTH`` whenever the state changes and at
least every ``period_s`` while the driver is alive.
"""

from __future__ import annotations

import random
from typing import Final

from pydantic import Field

from rovapp.bus import Bus
from rovapp.clock import Clock
from rovapp.messages import SensorHealth, SensorState, Topics
from rovapp.models import StrictModel

__all__ = ["Backoff", "HealthTracker", "ReconnectConfig"]

#: Time constant of the smoothed reading rate, s (as the bus's topic rate).
_RATE_TAU_S: Final = 2.0


class ReconnectConfig(StrictModel):
    """Reconnect policy after a device is lost."""

    initial_s: float = Field(0.5, gt=0, le=60, description="first backoff ceiling, s")
    max_s: float = Field(10.0, gt=0, le=600, description="backoff ceiling cap, s")
    factor: float = Field(2.0, ge=1, le=10, description="ceiling growth per failed attempt")


class Backoff:
    """Capped exponential backoff with jitter.

    Attempt ``n`` (from 0) waits a uniform random time in ``[c/2, c]`` with
    ``c = min(max_s, initial_s * factor**n)``: the jitter keeps drivers that lost power together
    from retrying in lock-step, the lower half keeps a retry from firing at once in a tight loop.

    Args:
        config: the policy.
        rng: random source (seed it in tests).
    """

    def __init__(self, config: ReconnectConfig, rng: random.Random | None = None) -> None:
        self._config = config
        self._rng = rng if rng is not None else random.Random()
        self.attempt = 0

    def ceiling(self) -> float:
        """The ceiling of the next delay."""
        c = self._config
        return min(c.max_s, c.initial_s * c.factor ** min(self.attempt, 64))

    def next_delay(self) -> float:
        """The delay before the next attempt; grows the ceiling."""
        ceiling = self.ceiling()
        self.attempt += 1
        return self._rng.uniform(ceiling / 2, ceiling)

    def reset(self) -> None:
        """Back to the first delay (after a session that delivered valid readings)."""
        self.attempt = 0


class HealthTracker:
    """Counters and state of one driver; publishes its record on the bus.

    Args:
        sensor: the driver instance's name.
        bus: where records go (``Topics.HEALTH``).
        clock: the driver's clock.
        period_s: longest time between two published records.
    """

    def __init__(self, sensor: str, bus: Bus, clock: Clock, *, period_s: float = 1.0) -> None:
        self.sensor = sensor
        self._bus = bus
        self._clock = clock
        self._period = period_s
        self.state = SensorState.STARTING
        self.detail = ""
        self.bad_checksums = 0
        self.timeouts = 0
        self.reconnects = 0
        self.rejected = 0
        self.readings = 0
        self.rate_hz = 0.0
        self.last_valid: float | None = None
        self._last_publish: float | None = None

    def valid(self, stamp: float) -> None:
        """A valid reading measured at ``stamp`` was published."""
        last = self.last_valid
        if last is not None and stamp > last:
            dt = stamp - last
            if self.rate_hz == 0.0:  # first interval of a session: start from it, not from 0
                self.rate_hz = 1.0 / dt
            else:
                self.rate_hz += min(1.0, dt / _RATE_TAU_S) * (1.0 / dt - self.rate_hz)
        self.last_valid = stamp
        self.readings += 1
        self._set(SensorState.OK, "")

    def reject(self, why: str) -> None:
        """A value was outside its physical range (or otherwise invalid) and dropped."""
        self.rejected += 1
        self._degrade(why)

    def timeout(self, why: str = "no reply") -> None:
        """An expected reply did not come in time."""
        self.timeouts += 1
        self._degrade(why)

    def lost(self, why: str) -> None:
        """The device is gone; the driver will reconnect."""
        self.rate_hz = 0.0
        self._set(SensorState.LOST, why)

    def stopped(self) -> None:
        """The driver ended."""
        self._set(SensorState.STOPPED, "")

    def _degrade(self, why: str) -> None:
        # only a working sensor degrades; a lost (or not yet started) one stays so until a
        # valid reading arrives, so "lost" cannot flicker to "degraded" on each retry
        if self.state in (SensorState.OK, SensorState.DEGRADED):
            self._set(SensorState.DEGRADED, why)
        else:
            self.detail = why
            self.maybe_publish()

    def _set(self, state: SensorState, detail: str) -> None:
        changed = state is not self.state
        self.state = state
        self.detail = detail
        self.maybe_publish(force=changed)

    def record(self) -> SensorHealth:
        """The current record."""
        now = self._clock.now()
        return SensorHealth(
            stamp=now,
            sensor=self.sensor,
            state=self.state,
            rate_hz=self.rate_hz,
            last_age_s=None if self.last_valid is None else now - self.last_valid,
            bad_checksums=self.bad_checksums,
            timeouts=self.timeouts,
            reconnects=self.reconnects,
            rejected=self.rejected,
            detail=self.detail,
        )

    def maybe_publish(self, *, force: bool = False) -> None:
        """Publish the record if forced or ``period_s`` has passed since the last one."""
        now = self._clock.now()
        if force or self._last_publish is None or now - self._last_publish >= self._period:
            self._last_publish = now
            self._bus.publish(Topics.HEALTH, self.record())
