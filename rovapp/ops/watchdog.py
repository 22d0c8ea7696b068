"""The watchdog hook of the control loop: ``heartbeat()`` each cycle, ``WATCHDOG=1`` from that.

systemd restarts the service when ``WATCHDOG=1`` stops arriving for ``WatchdogSec``. Pinging from
a timer of its own would only prove the event loop runs; the point is to prove the *control loop*
runs. So the control loop calls :meth:`Heartbeat.heartbeat` once per cycle, and the
:class:`WatchdogPinger` sends ``WATCHDOG=1`` every half timeout only if at least one heartbeat
arrived since its previous ping. A control loop that hangs on an await, crashes quietly or stops
being scheduled stops the pings, and systemd kills and restarts the service.

The control loop depends only on the :class:`Heartbeat` protocol (one method, no I/O, a few
nanoseconds); :data:`NULL_HEARTBEAT` is the default when nothing watches.
"""

from __future__ import annotations

import asyncio
from typing import Any, Protocol, runtime_checkable

from rovapp.clock import Clock
from rovapp.logs import get_logger
from rovapp.ops.notify import Notifier

__all__ = ["NULL_HEARTBEAT", "Heartbeat", "NullHeartbeat", "WatchdogPinger"]


@runtime_checkable
class Heartbeat(Protocol):
    """What the control loop calls once per completed cycle."""

    def heartbeat(self) -> None:
        """Record that one control cycle completed (cheap, never blocks, never raises)."""
        ...


class NullHeartbeat:
    """A heartbeat nobody listens to (tests, ``rovapp demo``, no systemd)."""

    __slots__ = ()

    def heartbeat(self) -> None:
        """Do nothing."""


#: The shared do-nothing heartbeat.
NULL_HEARTBEAT = NullHeartbeat()


class WatchdogPinger:
    """Service that turns control-loop heartbeats into ``WATCHDOG=1`` at a fixed interval.

    Args:
        notifier: where ``WATCHDOG=1`` goes.
        clock: the clock of the interval (virtual in tests).
        interval_s: seconds between pings; default ``notifier.watchdog_interval_s`` (half of
            ``WatchdogSec``). Without either, the pinger only counts heartbeats.
        log: a logger (default: ``ops.watchdog``).
    """

    name = "ops.watchdog"

    def __init__(
        self,
        notifier: Notifier,
        clock: Clock,
        interval_s: float | None = None,
        log: Any = None,
    ) -> None:
        self._notifier = notifier
        self._clock = clock
        self.interval_s = interval_s if interval_s is not None else notifier.watchdog_interval_s
        if self.interval_s is not None and self.interval_s <= 0:
            msg = f"watchdog interval must be > 0, got {self.interval_s}"
            raise ValueError(msg)
        self._log = log if log is not None else get_logger("ops.watchdog")
        self.beats = 0
        self.pings = 0
        self.missed = 0  # intervals that ended without a heartbeat
        self.last_beat: float | None = None
        self._beats_at_last_ping = 0

    def heartbeat(self) -> None:
        """Record one control cycle (the :class:`Heartbeat` interface)."""
        self.beats += 1
        self.last_beat = self._clock.now()

    def tick(self) -> bool:
        """One interval elapsed: ping if the control loop beat since the last tick.

        Nothing is missed before the first beat: the model loads and the ops services start
        before anything beats, and systemd only watches once READY=1 has been sent (start-up
        beats while it waits, :meth:`rovapp.app.App._wait_ready`).
        """
        if self.beats == 0:
            return False
        if self.beats > self._beats_at_last_ping:
            if self.missed:
                self._log.info("control_loop_resumed", missed_intervals=self.missed)
            self._beats_at_last_ping = self.beats
            self.missed = 0
            self.pings += 1
            self._notifier.watchdog()
            return True
        self.missed += 1
        if self.missed == 1:
            # Logged once per stall: systemd will act on it, the journal should say why.
            self._log.error("control_loop_stalled", last_beat=self.last_beat, beats=self.beats)
        return False

    async def run(self, ready: asyncio.Event) -> None:
        """Tick every ``interval_s`` until cancelled (only sets ``ready`` without an interval)."""
        ready.set()
        if self.interval_s is None:
            await asyncio.Event().wait()  # no watchdog configured: nothing to do until cancelled
        assert self.interval_s is not None
        deadline = self._clock.now()
        while True:
            deadline += self.interval_s
            await self._clock.sleep_until(deadline)
            self.tick()
