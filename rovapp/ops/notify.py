"""The systemd notify protocol (``sd_notify``): a few ``KEY=VALUE`` lines in one datagram.

systemd passes the address of its notify socket in ``$NOTIFY_SOCKET``: a filesystem path, or an
abstract-namespace name written with a leading ``@`` (sent as a leading NUL byte). Every state
change is one datagram of newline-separated assignments (``READY=1``, ``STATUS=running``). A
datagram on a unix socket never blocks for long (the kernel queues it or fails at once): these
calls are safe from the event loop; ``MSG_DONTWAIT`` makes that explicit.

Outside systemd (no ``$NOTIFY_SOCKET``) every call is a no-op, so ``rovapp run`` behaves the same
in a terminal and under the service manager.
"""

from __future__ import annotations

import os
import socket
from collections.abc import Mapping
from typing import Protocol

__all__ = ["DatagramSender", "Notifier", "UnixDatagramSender", "notify_address"]


class DatagramSender(Protocol):
    """Where notify datagrams go: the real unix socket, or a fake in tests."""

    def send(self, payload: bytes) -> None:
        """Send one datagram; raise ``OSError`` on failure."""
        ...

    def close(self) -> None:
        """Release the socket."""
        ...


def notify_address(value: str) -> str | bytes:
    """The socket address for a ``$NOTIFY_SOCKET`` value (``@name`` → abstract, NUL-prefixed).

    Raises:
        ValueError: the value is empty or not a unix socket address.
    """
    if value.startswith("@"):
        return b"\0" + value[1:].encode()
    if value.startswith("/"):
        return value
    msg = f"NOTIFY_SOCKET must be an absolute path or @abstract name, got {value!r}"
    raise ValueError(msg)


class UnixDatagramSender:
    """A connected-on-first-use ``AF_UNIX`` datagram socket to one address.

    Args:
        address: a filesystem path (``str``) or an abstract name (``bytes`` starting with NUL).
    """

    def __init__(self, address: str | bytes) -> None:
        self.address = address
        self._sock: socket.socket | None = None

    def send(self, payload: bytes) -> None:
        """Send ``payload`` as one datagram (non-blocking)."""
        if self._sock is None:
            self._sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM | socket.SOCK_CLOEXEC)
        self._sock.sendto(payload, socket.MSG_DONTWAIT, self.address)

    def close(self) -> None:
        """Close the socket (idempotent)."""
        if self._sock is not None:
            self._sock.close()
            self._sock = None


class Notifier:
    """Sends service state to systemd; inert when not started by systemd.

    Failures to send are counted, never raised: a broken notify socket must not take the vehicle
    down (systemd notices the missing READY or WATCHDOG by itself).

    Args:
        sender: the datagram sender, or ``None`` for a notifier that sends nothing.
        watchdog_usec: the watchdog timeout systemd announced (``$WATCHDOG_USEC``), if any.
    """

    def __init__(self, sender: DatagramSender | None, watchdog_usec: int | None = None) -> None:
        self._sender = sender
        self.watchdog_usec = watchdog_usec
        self.sent = 0
        self.errors = 0
        self.last_error: str = ""

    @classmethod
    def from_environ(cls, environ: Mapping[str, str] | None = None) -> Notifier:
        """Build from ``$NOTIFY_SOCKET``, ``$WATCHDOG_USEC`` and ``$WATCHDOG_PID``.

        The watchdog is only ours when ``$WATCHDOG_PID`` is unset or equals our pid (systemd sets
        it so a forked child does not ping on its parent's behalf).
        """
        env = os.environ if environ is None else environ
        address = env.get("NOTIFY_SOCKET", "")
        sender = UnixDatagramSender(notify_address(address)) if address else None
        usec: int | None = None
        pid = env.get("WATCHDOG_PID", "")
        if env.get("WATCHDOG_USEC", "").isdigit() and (not pid or pid == str(os.getpid())):
            usec = int(env["WATCHDOG_USEC"]) or None
        return cls(sender, usec)

    @property
    def enabled(self) -> bool:
        """True when a notify socket is configured."""
        return self._sender is not None

    @property
    def watchdog_interval_s(self) -> float | None:
        """How often to send ``WATCHDOG=1``: half the announced timeout, as systemd advises."""
        return None if self.watchdog_usec is None else self.watchdog_usec / 2e6

    def notify(self, **fields: str | int) -> bool:
        """Send ``KEY=VALUE`` assignments in one datagram; ``True`` if it was sent."""
        if self._sender is None or not fields:
            return False
        lines = []
        for key, value in fields.items():
            text = str(value)
            if "\n" in text:  # a newline would start a new assignment
                text = text.replace("\n", " ")
            lines.append(f"{key}={text}")
        try:
            self._sender.send("\n".join(lines).encode())
        except OSError as exc:
            self.errors += 1
            self.last_error = repr(exc)
            return False
        self.sent += 1
        return True

    def ready(self, status: str = "") -> bool:
        """``READY=1``: start-up finished (drivers healthy, autopilot link up)."""
        return self.notify(READY=1, STATUS=status) if status else self.notify(READY=1)

    def watchdog(self) -> bool:
        """``WATCHDOG=1``: the control loop is alive."""
        return self.notify(WATCHDOG=1)

    def stopping(self, status: str = "") -> bool:
        """``STOPPING=1``: shutdown has begun."""
        return self.notify(STOPPING=1, STATUS=status) if status else self.notify(STOPPING=1)

    def status(self, text: str) -> bool:
        """``STATUS=...``: a one-line state shown by ``systemctl status``."""
        return self.notify(STATUS=text)

    def close(self) -> None:
        """Close the socket."""
        if self._sender is not None:
            self._sender.close()
