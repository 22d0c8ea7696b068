"""Watching one service run from outside, as systemd and an operator would: no app internals.

:class:`NotifyListener` is the ``NOTIFY_SOCKET`` the service reports to (``STATUS=`` lines,
watchdog pings); :func:`lifecycle_state` reads the state off a ``STATUS=`` line; the host's
CPU counters (:func:`host_cpu_ticks`) show how busy the machine was meanwhile.
"""

from __future__ import annotations

import contextlib
import itertools
import socket
import time
from pathlib import Path

__all__ = ["NotifyListener", "host_busy_share", "host_cpu_ticks", "lifecycle_state"]


def lifecycle_state(status_line: str) -> str:
    """The lifecycle state a ``STATUS=`` line begins with (``""`` for none)."""
    # STATUS= begins with the lifecycle state: "running: mode ...", "idle, waiting for START"
    return status_line.split(":", 1)[0].split(",", 1)[0].strip()


class NotifyListener:
    """The fake NOTIFY_SOCKET: STATUS= lines and watchdog pings, as systemd would get them.

    Binding happens here (a script's listener, not an app component): a socket file left at
    ``path`` by an earlier run is replaced.
    """

    def __init__(self, path: Path) -> None:
        with contextlib.suppress(FileNotFoundError):
            if path.is_socket():
                path.unlink()
        self.sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
        try:
            self.sock.bind(str(path))
        except OSError:
            self.sock.close()
            raise
        #: The latest STATUS= line.
        self.status = ""
        #: When each WATCHDOG=1 arrived (monotonic).
        self.pings: list[float] = []

    def receive(self, timeout: float) -> bool:
        """Take one datagram within ``timeout`` s (False if none came)."""
        self.sock.settimeout(max(timeout, 0.01))
        try:
            data = self.sock.recv(65536)
        except TimeoutError:
            return False
        for line in data.decode(errors="replace").splitlines():
            key, _, value = line.partition("=")
            if key == "STATUS":
                self.status = value
            elif key == "WATCHDOG" and value == "1":
                self.pings.append(time.monotonic())
        return True

    def longest_ping_gap(self, since: float, until: float) -> float | None:
        """The longest stretch in ``since..until`` without a watchdog ping (``None``: no pings)."""
        inside = [since, *(t for t in self.pings if since <= t <= until), until]
        return max(b - a for a, b in itertools.pairwise(inside)) if self.pings else None

    def close(self) -> None:
        """Close the socket."""
        self.sock.close()


def host_cpu_ticks(stat: Path = Path("/proc/stat")) -> tuple[int, int] | None:
    """``(busy, total)`` CPU ticks of the whole host so far (Linux); ``None`` elsewhere."""
    try:
        first = stat.read_text(encoding="ascii").splitlines()[0].split()
    except (OSError, IndexError):
        return None
    ticks = [int(v) for v in first[1:9]]  # user nice system idle iowait irq softirq steal
    return sum(ticks) - ticks[3] - ticks[4], sum(ticks)


def host_busy_share(before: tuple[int, int] | None, after: tuple[int, int] | None) -> float | None:
    """The share of the host's CPU time that was busy between two :func:`host_cpu_ticks`."""
    if before is None or after is None or after[1] <= before[1]:
        return None
    return (after[0] - before[0]) / (after[1] - before[1])
