"""Byte transports for the vehicle link: UDP, TCP, serial and in-memory pairs.

Every transport has the same two-call interface, ``await send(data)`` and ``await recv()``
(one datagram or one read chunk), plus ``aclose()``; the link above never knows which one it
has, so tests and lockstep demos inject :func:`memory_pair` ends (or the simulator's own
datagram pairs) where the vehicle uses UDP.

URIs: ``udpin:HOST:PORT`` listens and talks to one peer only, locked onto by a
:class:`PeerLock` (BlueOS "GCS Client Link" style: the vehicle pushes, we wait for it),
``udpout:HOST:PORT`` sends first (to the simulator or a BlueOS udpin endpoint),
``tcp:HOST:PORT`` (SITL 5760), ``serial:DEVICE:BAUD``.
"""

from __future__ import annotations

import asyncio
import contextlib
import ipaddress
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Literal, Protocol, runtime_checkable

import structlog

from rovapp.errors import UsageError

__all__ = [
    "Address",
    "Endpoint",
    "MemoryTransport",
    "OwnedTransport",
    "PeerLock",
    "TcpTransport",
    "Transport",
    "TransportClosedError",
    "UdpTransport",
    "memory_pair",
    "open_transport",
    "parse_peer",
    "parse_uri",
]

_CLOSED = b""  # sentinel queued to wake a reader on close

#: A datagram source or destination: (IP address as the socket reports it, port).
Address = tuple[str, int]


class TransportClosedError(ConnectionError):
    """The transport was closed (by us or by the peer)."""


@runtime_checkable
class Transport(Protocol):
    """What the link needs from a byte transport (the simulator's memory ends fit it too).

    Closing is the opener's business: transports the link opens itself are closed by it, an
    injected one is closed by whoever made it.
    """

    async def send(self, data: bytes) -> None:
        """Send one datagram or write ``data`` to the stream."""
        ...

    async def recv(self) -> bytes:
        """Wait for the next datagram or stream chunk.

        Raises:
            ConnectionError: the transport is closed (ours raise :class:`TransportClosedError`).
        """
        ...


class OwnedTransport(Transport, Protocol):
    """A transport its opener closes (the link's own UDP, TCP or MAVSDK transport)."""

    async def aclose(self) -> None:
        """Close it; idempotent."""
        ...


@dataclass(frozen=True, slots=True)
class Endpoint:
    """A parsed connection URI."""

    kind: Literal["udpin", "udpout", "tcp", "serial", "memory"]
    host: str
    port: int  # the baud rate for serial

    def __str__(self) -> str:
        return f"{self.kind}:{self.host}:{self.port}"


def parse_uri(uri: str) -> Endpoint:
    """Parse ``udpin:HOST:PORT``, ``udpout:HOST:PORT``, ``tcp:HOST:PORT``, ``serial:DEV:BAUD``.

    Raises:
        UsageError: the URI is malformed.
    """
    kind, _, rest = uri.partition(":")
    host, _, port_text = rest.rpartition(":")
    if kind not in ("udpin", "udpout", "tcp", "serial", "memory") or not host:
        raise UsageError(f"bad connection {uri!r}: expected udpin|udpout|tcp|serial:HOST:PORT")
    try:
        port = int(port_text)
    except ValueError:
        raise UsageError(f"bad connection {uri!r}: {port_text!r} is not a number") from None
    limit = 4_000_000 if kind == "serial" else 65535
    if not 0 <= port <= limit:
        raise UsageError(f"bad connection {uri!r}: {port} out of range")
    return Endpoint(kind, host, port)  # type: ignore[arg-type]


_PEER_RULE = "HOST:PORT with HOST an IP address (IPv6 in brackets) and PORT 1-65535"


def parse_peer(text: str) -> Address:
    """Parse ``HOST:PORT`` (``127.0.0.1:14551``, ``[::1]:14551``) into a datagram address.

    HOST must be an IP address, not a name: it is compared with the source address of every
    datagram, which the socket reports as a number. The result is normalised the same way.

    Raises:
        ValueError: not of that form, a wildcard or multicast address, or a port out of range.
    """
    host, sep, port_text = text.rpartition(":")
    if not sep or not host or not port_text.isdigit():
        raise ValueError(f"expected {_PEER_RULE}")
    bracketed = host.startswith("[") and host.endswith("]")
    if bracketed:
        host = host[1:-1]
    elif ":" in host:
        raise ValueError(
            f"an IPv6 HOST needs brackets ([{host}]:{port_text}); expected {_PEER_RULE}"
        )
    try:
        ip = ipaddress.ip_address(host)
    except ValueError:
        raise ValueError(
            f"{host!r} is not an IP address (names are not resolved: datagrams are matched by"
            f" their numeric source address); expected {_PEER_RULE}"
        ) from None
    if bracketed and ip.version != 6:
        raise ValueError(f"brackets are for IPv6 addresses only; expected {_PEER_RULE}")
    if ip.is_unspecified or ip.is_multicast:
        raise ValueError(f"{host} is not one host's address; expected {_PEER_RULE}")
    port = int(port_text)
    if not 1 <= port <= 65535:
        raise ValueError(f"port {port} out of range; expected {_PEER_RULE}")
    return ip.compressed, port


def _show(addr: Address | None) -> str:
    if addr is None:
        return "none"
    host, port = addr
    return f"[{host}]:{port}" if ":" in host else f"{host}:{port}"


_WARN_TABLE = 32  # addresses rate-limited one by one; more at once share one entry
_OTHERS: Address = ("*", 0)


class PeerLock:
    """The one address a ``udpin`` transport accepts datagrams from and sends to.

    The decision needs two things that live in different places: the source address, which
    only the transport sees, and "this datagram carries the autopilot's HEARTBEAT", which needs
    a MAVLink parse. The transport asks a predicate (``accept``, the link's parse of that one
    datagram on its own) and keeps the address logic to itself. The other way round, the
    transport handing ``(data, address)`` up and the link telling it whom to lock onto, would
    put addresses into the ``Transport`` interface that TCP, serial and memory ends do not
    have, and a stranger's bytes would reach the link's parser before anyone had decided
    about them. Here they are dropped in ``datagram_received``, before they are queued.

    Rules, checked for every datagram:

    * **locked** (or pinned): from the peer, delivered; from any other address, dropped,
      counted in :attr:`strangers` and warned about at most once per ``warn_interval_s`` per
      address (with how many were dropped meanwhile).
    * **not yet locked**: a datagram that passes ``accept`` makes its sender the peer and is
      delivered; anything else (garbage, other frames, other systems' heartbeats) is dropped
      and counted in :attr:`unlocked`. Until then nothing is sent (the transport counts the
      sends it drops).
    * **re-lock** (not when pinned): the locked peer has sent nothing for longer than
      ``relock_after_s`` *and* ``may_relock()`` is true (the link: "the autopilot link is
      down"); then the first datagram from another address that passes ``accept`` moves the
      lock there, counted in :attr:`relocks` and logged as a warning with both addresses.
      A router restarted on a new port is picked up this way; a stranger cannot take over a
      live link, only one that has already failed (see ``docs/vehicle-link.md``).

    Args:
        accept: whether a datagram from a not-yet-trusted address may make it the peer.
        pinned: the peer, fixed up front (``[vehicle] peer``): sends go there from the start,
            no other address is ever accepted.
        relock_after_s: peer silence after which another address may take over; ``None``:
            never re-lock.
        may_relock: a further condition for a re-lock (default: always).
        now: time source, in seconds (the link passes its clock's ``now``).
        log: structlog logger (default ``rovapp.vehicle``).
        warn_interval_s: at most one stranger warning per address in this many seconds.
    """

    def __init__(
        self,
        accept: Callable[[bytes], bool],
        *,
        pinned: Address | None = None,
        relock_after_s: float | None = 3.0,
        may_relock: Callable[[], bool] | None = None,
        now: Callable[[], float] = time.monotonic,
        log: Any = None,
        warn_interval_s: float = 5.0,
    ) -> None:
        self._accept = accept
        self._may_relock = may_relock
        self._now = now
        self.log = log if log is not None else structlog.get_logger("rovapp.vehicle")
        self.pinned = pinned is not None
        #: Where datagrams are accepted from and sent to (``None``: not locked yet).
        self.peer: Address | None = pinned
        self.relock_after_s = None if self.pinned else relock_after_s
        self.warn_interval_s = warn_interval_s
        #: Datagrams dropped because they came from another address than the peer.
        self.strangers = 0
        #: Datagrams dropped before the lock (they did not pass ``accept``).
        self.unlocked = 0
        self.relocks = 0
        self._peer_seen = now()
        self._last_warn: dict[Address, float] = {}
        self._held: dict[Address, int] = {}

    def admit(self, data: bytes, addr: Address) -> bool:
        """Decide about one datagram from ``addr``: True to deliver it (see the class rules)."""
        now = self._now()
        peer = self.peer
        if addr == peer:
            self._peer_seen = now
            return True
        if peer is None:
            if self._accept(data):
                self.peer, self._peer_seen = addr, now
                self.log.info("vehicle peer locked", peer=_show(addr))
                self._last_warn.clear()  # a stranger's first warning is not held back by
                self._held.clear()  # the debug lines of the unlocked phase
                return True
            self.unlocked += 1
            self._rate_limited(addr, now, "debug", "datagram before the peer lock dropped")
            return False
        if self._relock_due(now) and self._accept(data):
            self.log.warning(
                "vehicle peer changed",
                old=_show(peer),
                new=_show(addr),
                silent_s=round(now - self._peer_seen, 3),
            )
            self.relocks += 1
            self.peer, self._peer_seen = addr, now
            self._last_warn.pop(addr, None)
            self._held.pop(addr, None)
            return True
        self.strangers += 1
        self._rate_limited(addr, now, "warning", "datagram from another address dropped")
        return False

    def _relock_due(self, now: float) -> bool:
        after = self.relock_after_s
        if after is None or now - self._peer_seen <= after:
            return False
        return self._may_relock is None or self._may_relock()

    def _rate_limited(self, addr: Address, now: float, level: str, event: str) -> None:
        key = addr
        if key not in self._last_warn and len(self._last_warn) >= _WARN_TABLE:
            # Forget addresses whose next datagram would be logged anyway; a flood from more
            # addresses than that shares one entry, so the log stays bounded too.
            for old, at in list(self._last_warn.items()):
                if now - at >= self.warn_interval_s:
                    del self._last_warn[old]
                    self._held.pop(old, None)
            if len(self._last_warn) >= _WARN_TABLE:
                key = _OTHERS
        dropped = self._held.get(key, 0) + 1
        last = self._last_warn.get(key)
        if last is not None and now - last < self.warn_interval_s:
            self._held[key] = dropped
            return
        self._last_warn[key] = now
        self._held[key] = 0
        getattr(self.log, level)(
            event,
            source=_show(addr) if key != _OTHERS else f"{_show(addr)} and other addresses",
            peer=_show(self.peer),
            dropped=dropped,
            strangers=self.strangers,
            unlocked=self.unlocked,
        )

    def __repr__(self) -> str:
        how = "pinned" if self.pinned else "learnt"
        return (
            f"<PeerLock {how} peer={_show(self.peer)} strangers={self.strangers}"
            f" unlocked={self.unlocked} relocks={self.relocks}>"
        )


class MemoryTransport:
    """One end of an in-process datagram pair (see :func:`memory_pair`).

    ``sent`` keeps every datagram this end sent, so a test can assert on the exact bytes.
    """

    def __init__(self, name: str = "memory", *, keep_sent: bool = False) -> None:
        self.name = name
        self._inbox: asyncio.Queue[bytes] = asyncio.Queue()
        self._peer: MemoryTransport | None = None
        self._closed = False
        self.keep_sent = keep_sent
        self.sent: list[bytes] = []

    def _connect(self, peer: MemoryTransport) -> None:
        self._peer = peer

    async def send(self, data: bytes) -> None:
        """Deliver ``data`` to the peer's inbox at once (never suspends)."""
        if self._closed:
            raise TransportClosedError(self.name)
        if self.keep_sent:
            self.sent.append(bytes(data))
        peer = self._peer
        if peer is not None and not peer._closed:
            peer._inbox.put_nowait(bytes(data))

    def feed(self, data: bytes) -> None:
        """Inject bytes as if the peer had sent them (replaying recorded traffic)."""
        self._inbox.put_nowait(bytes(data))

    async def recv(self) -> bytes:
        """Next datagram from the peer."""
        if self._closed:
            raise TransportClosedError(self.name)
        data = await self._inbox.get()
        if self._closed:
            raise TransportClosedError(self.name)
        return data

    async def aclose(self) -> None:
        """Close this end; its reader wakes with :class:`TransportClosedError`."""
        if not self._closed:
            self._closed = True
            self._inbox.put_nowait(_CLOSED)


def memory_pair(
    names: tuple[str, str] = ("app", "vehicle"), *, keep_sent: bool = False
) -> tuple[MemoryTransport, MemoryTransport]:
    """Two connected in-memory transports: what one sends, the other receives."""
    a = MemoryTransport(names[0], keep_sent=keep_sent)
    b = MemoryTransport(names[1], keep_sent=keep_sent)
    a._connect(b)
    b._connect(a)
    return a, b


class _UdpProtocol(asyncio.DatagramProtocol):
    def __init__(self, owner: UdpTransport) -> None:
        self._owner = owner

    def datagram_received(self, data: bytes, addr: tuple[str | Any, int]) -> None:
        self._owner._received(data, (str(addr[0]), int(addr[1])))  # IPv6 adds flow and scope

    def error_received(self, exc: Exception) -> None:
        # ICMP port unreachable while the simulator is not up yet: keep trying, count it.
        self._owner.errors += 1

    def connection_lost(self, exc: Exception | None) -> None:
        self._owner._inbox.put_nowait(_CLOSED)


class UdpTransport:
    """UDP in either direction; build it with :meth:`open`.

    ``udpin`` binds HOST:PORT and talks to the one peer its :class:`PeerLock` accepts: the
    vehicle link passes a lock that waits for the autopilot's HEARTBEAT; without one, the first
    address that sends anything becomes the peer. Datagrams from other addresses are dropped
    before they are queued, and nothing can be sent before the lock (unless the peer is
    pinned): those sends are dropped and counted. ``udpout`` sends to HOST:PORT from an
    ephemeral port on a connected socket, so the kernel delivers replies from that address only.
    """

    def __init__(self, endpoint: Endpoint, lock: PeerLock | None = None) -> None:
        self.endpoint = endpoint
        self._transport: asyncio.DatagramTransport | None = None
        self._inbox: asyncio.Queue[bytes] = asyncio.Queue()
        #: The udpin peer lock (``None`` for udpout).
        self.lock = lock
        self._closed = False
        self.errors = 0
        self.dropped_sends = 0

    @classmethod
    async def open(cls, endpoint: Endpoint, *, lock: PeerLock | None = None) -> UdpTransport:
        """Bind (udpin) or create the sending socket (udpout).

        Raises:
            UsageError: a ``lock`` for a udpout endpoint (it has one address already).
        """
        if endpoint.kind == "udpin":
            lock = lock if lock is not None else PeerLock(lambda _data: True)
        elif lock is not None:
            raise UsageError(f"{endpoint}: only udpin listens to several addresses (peer lock)")
        # The lock is in place before the socket exists: no datagram arrives unjudged.
        self = cls(endpoint, lock)
        loop = asyncio.get_running_loop()
        if endpoint.kind == "udpin":
            transport, _ = await loop.create_datagram_endpoint(
                lambda: _UdpProtocol(self), local_addr=(endpoint.host, endpoint.port)
            )
        else:
            transport, _ = await loop.create_datagram_endpoint(
                lambda: _UdpProtocol(self), remote_addr=(endpoint.host, endpoint.port)
            )
        self._transport = transport
        return self

    @property
    def peer(self) -> Address | None:
        """Where datagrams are sent: the locked udpin peer, or the udpout endpoint."""
        if self.lock is None:
            return self.endpoint.host, self.endpoint.port
        return self.lock.peer

    @property
    def local_address(self) -> tuple[str, int]:
        """The bound (host, port)."""
        if self._transport is None:
            raise TransportClosedError(str(self.endpoint))
        host, port = self._transport.get_extra_info("sockname")[:2]
        return str(host), int(port)

    def _received(self, data: bytes, addr: Address) -> None:
        if self.lock is not None and not self.lock.admit(data, addr):
            return
        self._inbox.put_nowait(data)

    async def send(self, data: bytes) -> None:
        """Send one datagram to the peer (never suspends: UDP has no backpressure)."""
        if self._closed or self._transport is None:
            raise TransportClosedError(str(self.endpoint))
        if self.lock is None:
            self._transport.sendto(data)
            return
        peer = self.lock.peer
        if peer is None:
            self.dropped_sends += 1
            return
        self._transport.sendto(data, peer)

    async def recv(self) -> bytes:
        """Next datagram."""
        if self._closed:
            raise TransportClosedError(str(self.endpoint))
        data = await self._inbox.get()
        if self._closed or data == _CLOSED:
            raise TransportClosedError(str(self.endpoint))
        return data

    async def aclose(self) -> None:
        """Close the socket."""
        if not self._closed:
            self._closed = True
            if self._transport is not None:
                self._transport.close()
            self._inbox.put_nowait(_CLOSED)


class TcpTransport:
    """A stream (TCP or serial) read in chunks of whatever arrived."""

    def __init__(
        self, name: str, reader: asyncio.StreamReader, writer: asyncio.StreamWriter
    ) -> None:
        self.name = name
        self._reader = reader
        self._writer = writer
        self._closed = False

    @classmethod
    async def open(cls, endpoint: Endpoint) -> TcpTransport:
        """Connect to a TCP server (ArduSub SITL's console port 5760) or open a serial port."""
        if endpoint.kind == "serial":
            # Imported here: pyserial is only needed on the vehicle.
            from serial_asyncio_fast import open_serial_connection  # noqa: PLC0415

            reader, writer = await open_serial_connection(url=endpoint.host, baudrate=endpoint.port)
        else:
            reader, writer = await asyncio.open_connection(endpoint.host, endpoint.port)
        return cls(str(endpoint), reader, writer)

    async def send(self, data: bytes) -> None:
        """Write ``data``; the write is issued before the drain suspends."""
        if self._closed:
            raise TransportClosedError(self.name)
        self._writer.write(data)
        await self._writer.drain()

    async def recv(self) -> bytes:
        """Whatever bytes are available (at least one)."""
        if self._closed:
            raise TransportClosedError(self.name)
        data = await self._reader.read(4096)
        if not data:
            raise TransportClosedError(self.name)
        return data

    async def aclose(self) -> None:
        """Close the stream."""
        if not self._closed:
            self._closed = True
            self._writer.close()
            with contextlib.suppress(ConnectionError, OSError):  # already reset by the peer
                await self._writer.wait_closed()


async def open_transport(uri: str, *, lock: PeerLock | None = None) -> UdpTransport | TcpTransport:
    """Open the transport a connection URI names (``lock``: the udpin peer lock).

    Raises:
        UsageError: malformed URI, ``memory:`` (those ends are injected, not opened), or a
            ``lock`` for anything but udpin.
        OSError: the socket or port cannot be opened.
    """
    endpoint = parse_uri(uri)
    if endpoint.kind in ("udpin", "udpout"):
        return await UdpTransport.open(endpoint, lock=lock)
    if lock is not None:
        raise UsageError(f"{uri!r}: only udpin listens to several addresses (peer lock)")
    if endpoint.kind in ("tcp", "serial"):
        return await TcpTransport.open(endpoint)
    raise UsageError(f"{uri!r}: memory transports are passed in by the caller, not opened")
