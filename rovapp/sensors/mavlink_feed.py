"""The MAVLink-fed transport: autopilot telemetry from the vehicle link, via the bus.

The vehicle link owns the one MAVLink connection and fans decoded messages out on
``Topics.TELEMETRY``; a driver reading the autopilot's compass or pressure sensor subscribes here
instead of opening a second connection (MAVSDK's lesson: one subscription per external stream).
"""

from __future__ import annotations

from collections.abc import Iterable

from rovapp.bus import BoundedQueue, Bus
from rovapp.messages import MavlinkTelemetry, Topics

__all__ = ["TelemetryFeed"]


class TelemetryFeed:
    """A subscription to the named telemetry messages. Use :meth:`open`.

    Args:
        bus: the bus the vehicle link publishes on.
        names: MAVLink message names wanted (e.g. ``{"ATTITUDE"}``).
        subscriber: the subscription's name in bus statistics.
        maxsize: messages buffered before the oldest is dropped.
    """

    def __init__(
        self, bus: Bus, names: Iterable[str], subscriber: str, *, maxsize: int = 16
    ) -> None:
        self._bus = bus
        self.names = frozenset(names)
        self._subscriber = subscriber
        self._maxsize = maxsize
        self._queue: BoundedQueue[MavlinkTelemetry] | None = None

    @classmethod
    async def open(
        cls, bus: Bus, names: Iterable[str], subscriber: str, *, maxsize: int = 16
    ) -> TelemetryFeed:
        """Subscribe."""
        feed = cls(bus, names, subscriber, maxsize=maxsize)
        # Filtered at publish: the other ~40 telemetry messages a second neither wake this
        # driver nor crowd its queue (ATTITUDE alone would otherwise share 16 slots with all).
        names = feed.names
        feed._queue = bus.queue(
            Topics.TELEMETRY, subscriber, maxsize, accept=lambda m: m.name in names
        )
        return feed

    @property
    def dropped(self) -> int:
        """Telemetry messages dropped because the driver fell behind."""
        return 0 if self._queue is None else self._queue.dropped

    async def receive(self) -> MavlinkTelemetry:
        """The next wanted message (the subscription takes no others).

        Raises:
            RuntimeError: the feed is not open.
        """
        queue = self._queue
        if queue is None:
            msg = "telemetry feed is not open"
            raise RuntimeError(msg)
        return await queue.get()

    async def aclose(self) -> None:
        """Unsubscribe (idempotent)."""
        if self._queue is not None:
            self._queue.close()
            self._queue = None
