"""Byte transports for the vehicle link: UDP, TCP, serial and in-memory pairs.

Every transport has the same two-call interface, ``await send(data)`` and ``await recv()``
(one datagram or one read chunk), plus ``aclose()``; the link above never knows which one it
has, so tests and lockstep demos inject :func:`memory_pair` ends (or the simulator's own
datagram pairs) where the vehicle uses UDP.

URIs: ``udpin:HOST:PORT`` listens and replies to whoever sent last (BlueOS "GCS Server Link"
style, the server waits for the client), ``udpout:HOST:PORT`` sends first (to the simulator or a
BlueOS udpin endpoint), ``tcp:HOST:PORT`` (SITL 5760), ``serial:DEVICE:BAUD``.
"""

from __future__ import annotations

import asyncio
import contextlib
from dataclasses import dataclass
from typing import Literal, Protocol, runtime_checkable

from rovapp.errors import UsageError

__all__ = [
    "Endpoint",
    "MemoryTransport",
    "TcpTransport",
    "Transport",
    "TransportClosedError",
    "UdpTransport",
    "memory_pair",
    "open_transport",
    "parse_uri",
]

_CLOSED = b""  # sentinel queued to wake a reader on close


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

    def datagram_received(self, data: bytes, addr: tuple[str, int]) -> None:
        self._owner._received(data, addr)

    def error_received(self, exc: Exception) -> None:
        # ICMP port unreachable while the simulator is not up yet: keep trying, count it.
        self._owner.errors += 1

    def connection_lost(self, exc: Exception | None) -> None:
        self._owner._inbox.put_nowait(_CLOSED)


class UdpTransport:
    """UDP in either direction; build it with :meth:`open`.

    ``udpin`` binds HOST:PORT and sends to the address it last heard from (nothing can be sent
    before the first datagram arrives: those sends are dropped and counted). ``udpout`` sends
    to HOST:PORT from an ephemeral port and accepts replies from that address only.
    """

    def __init__(self, endpoint: Endpoint) -> None:
        self.endpoint = endpoint
        self._transport: asyncio.DatagramTransport | None = None
        self._inbox: asyncio.Queue[bytes] = asyncio.Queue()
        self._peer: tuple[str, int] | None = None
        self._closed = False
        self.errors = 0
        self.dropped_sends = 0

    @classmethod
    async def open(cls, endpoint: Endpoint) -> UdpTransport:
        """Bind (udpin) or create the sending socket (udpout)."""
        self = cls(endpoint)
        loop = asyncio.get_running_loop()
        if endpoint.kind == "udpin":
            transport, _ = await loop.create_datagram_endpoint(
                lambda: _UdpProtocol(self), local_addr=(endpoint.host, endpoint.port)
            )
        else:
            transport, _ = await loop.create_datagram_endpoint(
                lambda: _UdpProtocol(self), remote_addr=(endpoint.host, endpoint.port)
            )
            self._peer = (endpoint.host, endpoint.port)
        self._transport = transport
        return self

    @property
    def local_address(self) -> tuple[str, int]:
        """The bound (host, port)."""
        if self._transport is None:
            raise TransportClosedError(str(self.endpoint))
        host, port = self._transport.get_extra_info("sockname")[:2]
        return str(host), int(port)

    def _received(self, data: bytes, addr: tuple[str, int]) -> None:
        if self.endpoint.kind == "udpin":
            self._peer = addr
        self._inbox.put_nowait(data)

    async def send(self, data: bytes) -> None:
        """Send one datagram (never suspends: UDP has no backpressure)."""
        if self._closed or self._transport is None:
            raise TransportClosedError(str(self.endpoint))
        if self._peer is None:
            self.dropped_sends += 1
            return
        if self.endpoint.kind == "udpin":
            self._transport.sendto(data, self._peer)
        else:
            self._transport.sendto(data)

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


async def open_transport(uri: str) -> UdpTransport | TcpTransport:
    """Open the transport a connection URI names.

    Raises:
        UsageError: malformed URI or ``memory:`` (those ends are injected, not opened).
        OSError: the socket or port cannot be opened.
    """
    endpoint = parse_uri(uri)
    if endpoint.kind in ("udpin", "udpout"):
        return await UdpTransport.open(endpoint)
    if endpoint.kind in ("tcp", "serial"):
        return await TcpTransport.open(endpoint)
    raise UsageError(f"{uri!r}: memory transports are passed in by the caller, not opened")
