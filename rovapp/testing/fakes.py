"""First-class fakes for tests and dry runs: a scripted sensor, a recording output stage.

They implement the same protocols as the real parts and are driven by the injected clock, so a
test advances a :class:`~rovapp.clock.VirtualClock` instead of sleeping.
"""

from __future__ import annotations

import asyncio
from collections.abc import Callable
from dataclasses import dataclass, field

from rovapp.bus import Bus, Topic
from rovapp.clock import Clock
from rovapp.messages import FusedCommand, SensorHealth, SensorState, Topics

__all__ = ["FakeOutput", "FakeSensor", "Journal"]


@dataclass
class Journal:
    """An ordered record of lifecycle events shared by fakes (``"<name>.<event>"``)."""

    events: list[str] = field(default_factory=list)

    def note(self, event: str) -> None:
        """Append one event."""
        self.events.append(event)


class FakeSensor:
    """Publishes ``make(now)`` on ``topic`` every ``period`` seconds of the injected clock.

    Args:
        name: driver name.
        bus: where to publish.
        clock: the clock driving the period.
        topic: the topic to publish on.
        make: builds the message for time ``now``.
        period: seconds between messages.
        journal: optional lifecycle record (``started``, ``cancelled``).
    """

    def __init__(
        self,
        name: str,
        bus: Bus,
        clock: Clock,
        topic: Topic[object],
        make: Callable[[float], object],
        period: float = 0.1,
        journal: Journal | None = None,
    ) -> None:
        self.name = name
        self._bus, self._clock, self._topic, self._make = bus, clock, topic, make
        self.period = period
        self.journal = journal if journal is not None else Journal()
        self.published = 0

    async def run(self, ready: asyncio.Event) -> None:
        """Publish until cancelled."""
        self.journal.note(f"{self.name}.started")
        next_t = self._clock.now()
        try:
            while True:
                self._bus.publish(self._topic, self._make(self._clock.now()))
                self.published += 1
                ready.set()
                next_t += self.period
                await self._clock.sleep_until(next_t)
        except asyncio.CancelledError:
            self.journal.note(f"{self.name}.cancelled")
            raise

    def health(self) -> SensorHealth:
        """Always healthy."""
        return SensorHealth(self._clock.now(), self.name, SensorState.OK, 1 / self.period, 0.0)


class FakeOutput:
    """An output stage that records the fused commands it would send, and its safe stop.

    It reads ``Topics.FUSED`` with latest-value semantics once per ``period``, like the real
    output stage, and sends neutral when the newest command is older than ``deadline``.
    """

    name = "output"

    def __init__(
        self,
        bus: Bus,
        clock: Clock,
        period: float = 0.05,
        deadline: float = 0.3,
        journal: Journal | None = None,
    ) -> None:
        self._bus, self._clock = bus, clock
        self.period, self.deadline = period, deadline
        self.journal = journal if journal is not None else Journal()
        self.sent: list[tuple[float, FusedCommand]] = []
        self.latched_neutral = False
        self.disarmed = False
        # Subscribed at construction so no command published before run() starts is missed.
        self._sub = bus.latest(Topics.FUSED, "fake-output")

    async def run(self, ready: asyncio.Event) -> None:
        """Send at a fixed rate until cancelled."""
        sub = self._sub
        ready.set()
        next_t = self._clock.now()
        try:
            while True:
                now = self._clock.now()
                cmd = sub.peek()
                if self.latched_neutral or cmd is None or now - cmd.stamp > self.deadline:
                    cmd = FusedCommand(now)
                self.sent.append((now, cmd))
                next_t += self.period
                await self._clock.sleep_until(next_t)
        except asyncio.CancelledError:
            self.journal.note("output.cancelled")
            raise
        finally:
            sub.close()

    async def safe_stop(self) -> None:
        """Latch neutral, record it, then 'disarm'."""
        self.latched_neutral = True
        self.sent.append((self._clock.now(), FusedCommand(self._clock.now())))
        self.journal.note("output.neutral")
        self.disarmed = True
        self.journal.note("output.disarmed")

    async def shutdown(self) -> None:
        """The app's exit: this fake always commands the vehicle, so :meth:`safe_stop`."""
        await self.safe_stop()
