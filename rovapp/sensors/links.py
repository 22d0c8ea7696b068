"""Byte transports of the sensor drivers: one small interface, a UDP and a serial implementation.

A driver talks to a :class:`ByteLink`: ``send`` bytes, ``receive`` the next chunk, ``aclose``.
Chunks have no meaning (a serial read may split or join frames); the protocol parsers reassemble.
Links are opened by a :data:`LinkOpener` — :func:`open_link` for the real ones, or a fake from
:mod:`rovapp.sensors.fakes` in tests — so a driver never knows which it has (httpcore's injected
network backends are the model).
"""

from __future__ import annotations

import asyncio
from collections import deque
from collections.abc import Awaitable, Callable
from typing import Protocol

from rovapp.sensors.uri import ConnectSpec, parse_connect_uri

__all__ = [
    "LINK_OPENER_SERVICE",
    "ByteLink",
    "DatagramEnd",
    "DatagramEndLink",
    "LinkClosedError",
    "LinkOpener",
    "SerialLink",
    "UdpLink",
    "datagram_opener",
    "open_link",
    "opener_from",
]

#: Datagrams buffered before the oldest is dropped: a driver that stalls must not grow memory.
_UDP_BACKLOG = 64
#: Largest serial read per chunk.
_SERIAL_CHUNK = 4096


class LinkClosedError(ConnectionError):
    """The link is gone (port unplugged, peer refused, closed); the driver reconnects."""


class ByteLink(Protocol):
    """A bidirectional byte transport."""

    async def send(self, data: bytes) -> None:
        """Write ``data`` (one datagram on UDP).

        Raises:
            LinkClosedError: the link is gone.
        """
        ...

    async def receive(self) -> bytes:
        """Wait for and return the next chunk of received bytes.

        Raises:
            LinkClosedError: the link is gone.
        """
        ...

    async def aclose(self) -> None:
        """Close the link (idempotent)."""
        ...


#: Opens the link a ``connect`` URI names.
LinkOpener = Callable[[str], Awaitable[ByteLink]]


class _DatagramQueue(asyncio.DatagramProtocol):
    def __init__(self) -> None:
        self.items: deque[bytes] = deque(maxlen=_UDP_BACKLOG)
        self.error: Exception | None = None
        self.dropped = 0
        self.waiter: asyncio.Future[None] | None = None

    def _wake(self) -> None:
        if self.waiter is not None and not self.waiter.done():
            self.waiter.set_result(None)

    def datagram_received(self, data: bytes, addr: tuple[str | object, int]) -> None:
        if len(self.items) == self.items.maxlen:
            self.dropped += 1
        self.items.append(data)
        self._wake()

    def error_received(self, exc: Exception) -> None:
        # ICMP port unreachable arrives here as ConnectionRefusedError: the device is not there.
        self.error = exc
        self._wake()

    def connection_lost(self, exc: Exception | None) -> None:
        self.error = exc or LinkClosedError("UDP endpoint closed")
        self._wake()


class UdpLink:
    """A connected UDP socket to a Ping device bridge (BlueOS: Ping1D 9090, Ping360 9092).

    Use :meth:`open`; the constructor only stores the spec.
    """

    def __init__(self, host: str, port: int) -> None:
        self.host = host
        self.port = port
        self._transport: asyncio.DatagramTransport | None = None
        self._proto = _DatagramQueue()

    @classmethod
    async def open(cls, host: str, port: int) -> UdpLink:
        """Create the endpoint connected to ``host:port``.

        Raises:
            LinkClosedError: the address cannot be resolved or the socket cannot be created.
        """
        link = cls(host, port)
        loop = asyncio.get_running_loop()
        try:
            transport, _ = await loop.create_datagram_endpoint(
                lambda: link._proto, remote_addr=(host, port)
            )
        except OSError as exc:
            raise LinkClosedError(f"udp:{host}:{port}: {exc}") from exc
        link._transport = transport
        return link

    @property
    def dropped(self) -> int:
        """Datagrams dropped because the reader fell behind."""
        return self._proto.dropped

    def _check(self) -> asyncio.DatagramTransport:
        error = self._proto.error
        if error is not None:
            raise LinkClosedError(f"udp:{self.host}:{self.port}: {error}")
        if self._transport is None or self._transport.is_closing():
            raise LinkClosedError(f"udp:{self.host}:{self.port}: closed")
        return self._transport

    async def send(self, data: bytes) -> None:
        """Send one datagram."""
        self._check().sendto(data)

    async def receive(self) -> bytes:
        """Return the next datagram."""
        proto = self._proto
        while not proto.items:
            self._check()
            proto.waiter = asyncio.get_running_loop().create_future()
            try:
                await proto.waiter
            finally:
                proto.waiter = None
        return proto.items.popleft()

    async def aclose(self) -> None:
        """Close the socket."""
        if self._transport is not None:
            self._transport.close()
            self._transport = None


class SerialLink:
    """A serial port through pyserial-asyncio-fast (non-blocking reads on the event loop).

    Use :meth:`open`; the constructor only stores the spec.
    """

    def __init__(self, device: str, baud: int) -> None:
        self.device = device
        self.baud = baud
        self._reader: asyncio.StreamReader | None = None
        self._writer: asyncio.StreamWriter | None = None

    @classmethod
    async def open(cls, device: str, baud: int) -> SerialLink:
        """Open ``device`` at ``baud``, 8N1.

        Raises:
            LinkClosedError: the port does not exist, is busy or not permitted.
        """
        import serial_asyncio_fast  # noqa: PLC0415 - only needed on a real serial port

        link = cls(device, baud)
        try:
            link._reader, link._writer = await serial_asyncio_fast.open_serial_connection(
                url=device, baudrate=baud
            )
        except (OSError, ValueError) as exc:  # serial.SerialException is an OSError
            raise LinkClosedError(f"serial:{device}:{baud}: {exc}") from exc
        return link

    async def send(self, data: bytes) -> None:
        """Write and drain."""
        if self._writer is None:
            raise LinkClosedError(f"serial:{self.device}: closed")
        try:
            self._writer.write(data)
            await self._writer.drain()
        except OSError as exc:
            raise LinkClosedError(f"serial:{self.device}: {exc}") from exc

    async def receive(self) -> bytes:
        """Return whatever bytes the port has next."""
        if self._reader is None:
            raise LinkClosedError(f"serial:{self.device}: closed")
        try:
            data = await self._reader.read(_SERIAL_CHUNK)
        except OSError as exc:
            raise LinkClosedError(f"serial:{self.device}: {exc}") from exc
        if not data:
            raise LinkClosedError(f"serial:{self.device}: end of stream (unplugged?)")
        return data

    async def aclose(self) -> None:
        """Close the port."""
        writer, self._writer, self._reader = self._writer, None, None
        if writer is not None:
            writer.close()


async def open_link(uri: str) -> ByteLink:
    """Open the byte link a ``connect`` URI names (``udp:`` or ``serial:``).

    Raises:
        LinkClosedError: the device cannot be opened.
        ValueError: the URI is malformed or names a non-byte transport.
    """
    spec: ConnectSpec = parse_connect_uri(uri)
    if spec.kind == "udp":
        return await UdpLink.open(spec.host, spec.port)
    if spec.kind == "serial":
        return await SerialLink.open(spec.device, spec.baud)
    msg = f"{uri!r} is not a byte transport (udp: or serial:)"
    raise ValueError(msg)


class DatagramEnd(Protocol):
    """An in-memory datagram end (``rovapp.sim.transports.MemoryDatagramEnd`` satisfies it)."""

    async def send(self, data: bytes) -> None:
        """Send one datagram."""
        ...

    async def recv(self) -> bytes:
        """The next datagram; raises ``ConnectionError`` once closed."""
        ...

    def close(self) -> None:
        """Close both ends."""
        ...


class DatagramEndLink:
    """A :class:`ByteLink` over an in-memory datagram end (lockstep runs against the simulator).

    Args:
        end: the application's end of a memory datagram pair.
    """

    def __init__(self, end: DatagramEnd) -> None:
        self._end = end

    async def send(self, data: bytes) -> None:
        """Send one datagram."""
        try:
            await self._end.send(data)
        except ConnectionError as exc:
            raise LinkClosedError(str(exc)) from exc

    async def receive(self) -> bytes:
        """The next datagram."""
        try:
            return await self._end.recv()
        except ConnectionError as exc:
            raise LinkClosedError(str(exc)) from exc

    async def aclose(self) -> None:
        """Close the pair."""
        self._end.close()


def datagram_opener(ends: dict[str, Callable[[], DatagramEnd]]) -> LinkOpener:
    """A :data:`LinkOpener` that maps ``connect`` URIs to fresh in-memory datagram ends.

    For lockstep composition: ``{"udp:127.0.0.1:9090": lambda: runner.memory_link("ping1d")}``.
    Each open (also each reconnect) asks the factory for a new end. URIs not in ``ends`` are
    opened for real.
    """

    async def open_(uri: str) -> ByteLink:
        factory = ends.get(uri)
        if factory is None:
            return await open_link(uri)
        return DatagramEndLink(factory())

    return open_


#: ``PluginContext.services`` key under which the app (or a test) may inject a :data:`LinkOpener`.
LINK_OPENER_SERVICE = "sensors.link_opener"


def opener_from(services: object) -> LinkOpener:
    """The injected link opener from a ``services`` mapping, else :func:`open_link`."""
    getter = getattr(services, "get", None)
    found = getter(LINK_OPENER_SERVICE) if getter is not None else None
    return found if callable(found) else open_link
