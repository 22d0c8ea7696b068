"""First-class fakes for the ops tests: a control loop that beats (and can hang), a notify socket.

:class:`FakeControlLoop` is what the navigation stack's control loop will be to the watchdog: it
calls ``heartbeat()`` once per cycle; :meth:`FakeControlLoop.stall` makes it hang on an await the
way a deadlocked loop would. :class:`NotifySocket` is a bound ``AF_UNIX`` datagram socket standing
in for systemd's, read without blocking.
"""

from __future__ import annotations

import asyncio
import socket
from pathlib import Path

from rovapp.clock import Clock
from rovapp.ops.watchdog import Heartbeat

__all__ = ["FakeControlLoop", "NotifySocket"]


class FakeControlLoop:
    """A control-stage service that beats every ``period`` until stalled.

    Args:
        clock: the clock of the period.
        heartbeat: what to call each cycle.
        period: seconds per cycle.
    """

    name = "control"

    def __init__(self, clock: Clock, heartbeat: Heartbeat, period: float = 0.05) -> None:
        self._clock = clock
        self._heartbeat = heartbeat
        self.period = period
        self.cycles = 0
        self._stalled = False
        self._unstall: asyncio.Event | None = None

    def stall(self) -> None:
        """Hang at the next cycle (an await that never completes) until :meth:`resume`."""
        self._stalled = True

    def resume(self) -> None:
        """Continue after a stall."""
        self._stalled = False
        if self._unstall is not None:
            self._unstall.set()

    async def run(self, ready: asyncio.Event) -> None:
        """Beat until cancelled."""
        ready.set()
        deadline = self._clock.now()
        while True:
            if self._stalled:
                self._unstall = asyncio.Event()
                await self._unstall.wait()
                deadline = self._clock.now()
            self.cycles += 1
            self._heartbeat.heartbeat()
            deadline += self.period
            await self._clock.sleep_until(deadline)


class NotifySocket:
    """A bound datagram socket to point ``NOTIFY_SOCKET`` at; collects what arrives.

    Args:
        path: a filesystem path, or ``None`` for an abstract-namespace name.
    """

    def __init__(self, path: Path | None = None) -> None:
        self._sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
        if path is None:
            self._sock.bind(b"\0rovapp-test-" + str(id(self)).encode())
            name = self._sock.getsockname()
            assert isinstance(name, bytes)
            self.address = "@" + name[1:].decode()
        else:
            self._sock.bind(str(path))
            self.address = str(path)
        self._sock.setblocking(False)
        self.messages: list[dict[str, str]] = []

    def receive(self) -> list[dict[str, str]]:
        """Read every queued datagram (without waiting); return the new ones, parsed."""
        new = []
        while True:
            try:
                data = self._sock.recv(65536)
            except BlockingIOError:
                break
            fields = dict(line.split("=", 1) for line in data.decode().splitlines() if line)
            new.append(fields)
        self.messages += new
        return new

    def close(self) -> None:
        """Close the socket."""
        self._sock.close()
