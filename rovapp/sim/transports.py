"""Thin transports for the sans-I/O cores: UDP and TCP servers, and in-memory datagram pipes.

A :class:`CoreEndpoint` owns one core (autopilot or Ping device): bytes from any transport go
into ``core.feed`` tagged with the link they came from, and everything the core emits is sent to
every attached sink - all live UDP peers, all TCP connections, all in-memory pipes - as the
BlueOS serial/UDP bridges and mavlink-router do. Servers are asyncio protocols (no tasks of
their own); they bind to loopback unless configured otherwise.
"""

from __future__ import annotations

import asyncio
import collections
from collections.abc import Callable, Hashable
from typing import Protocol, cast

from rovapp.clock import Clock

__all__ = [
    "CoreEndpoint",
    "MemoryDatagramEnd",
    "MemoryDatagramPair",
    "TcpCoreServer",
    "UdpCoreServer",
    "WireCore",
]


class WireCore(Protocol):
    """A sans-I/O protocol core: bytes in with a time and a link, datagrams out."""

    def feed(self, data: bytes, now: float, link: Hashable = None) -> None:
        """Take bytes received at ``now`` from client ``link``."""
        ...

    def tick(self, now: float) -> None:
        """Advance the core's own time-driven work to ``now``."""
        ...

    def drain(self) -> list[bytes]:
        """Return and forget the datagrams produced so far."""
        ...

    def forget(self, link: Hashable) -> None:
        """Drop the per-link state (parser) of a link that is gone."""
        ...


class _Sink(Protocol):
    def deliver(self, data: bytes) -> None: ...


class CoreEndpoint:
    """Connects one core to any number of transports.

    Args:
        name: label used in logs and task names (``"mavlink"``, ``"ping1d"``...).
        core: the sans-I/O core.
        clock: the time source ``feed`` is stamped with.
    """

    def __init__(self, name: str, core: WireCore, clock: Clock) -> None:
        self.name = name
        self.core = core
        self._clock = clock
        self._sinks: list[_Sink] = []
        #: Datagrams received / sent (each sent datagram counted once, whatever the fan-out).
        self.rx = 0
        self.tx = 0

    def attach(self, sink: _Sink) -> None:
        """Send the core's output to ``sink`` from now on."""
        self._sinks.append(sink)

    def detach(self, sink: _Sink) -> None:
        """Stop sending to ``sink`` (a closed connection)."""
        if sink in self._sinks:
            self._sinks.remove(sink)

    def forget(self, link: Hashable) -> None:
        """Tell the core a client link is gone (closed TCP stream, expired UDP peer)."""
        self.core.forget(link)

    def receive(self, data: bytes, link: Hashable) -> None:
        """Feed bytes from ``link`` and send the immediate replies."""
        self.rx += 1
        self.core.feed(data, self._clock.now(), link)
        self.flush()

    def flush(self) -> None:
        """Send everything the core has produced to every sink."""
        out = self.core.drain()
        if not out:
            return
        self.tx += len(out)
        for sink in list(self._sinks):
            for data in out:
                sink.deliver(data)


class MemoryDatagramEnd:
    """One end of a :class:`MemoryDatagramPair`; the app's drivers use it as their transport.

    ``send`` hands the datagram to the other end at once (a sim-side end feeds its core
    synchronously, so replies are queued before ``send`` returns: lockstep-friendly and
    deterministic). ``recv`` waits for the next datagram. The queue is bounded like a socket
    buffer: when full, the oldest datagram is dropped and counted.
    """

    def __init__(self, maxsize: int = 4096) -> None:
        self._queue: collections.deque[bytes] = collections.deque()
        self._maxsize = maxsize
        self._ready = asyncio.Event()
        self._peer: MemoryDatagramEnd | None = None
        self._handler: Callable[[bytes], None] | None = None
        self._closed = False
        #: Datagrams dropped because the receive queue was full.
        self.dropped = 0

    def set_handler(self, handler: Callable[[bytes], None] | None) -> None:
        """Deliver incoming datagrams to ``handler`` instead of the queue (the sim side)."""
        self._handler = handler

    def deliver(self, data: bytes) -> None:
        """Accept one datagram from the peer (called by the peer's ``send``)."""
        if self._closed:
            return
        if self._handler is not None:
            self._handler(data)
            return
        if len(self._queue) >= self._maxsize:
            self._queue.popleft()
            self.dropped += 1
        self._queue.append(data)
        self._ready.set()

    def send_nowait(self, data: bytes) -> None:
        """Send one datagram to the other end without yielding."""
        if self._closed:
            raise ConnectionError("memory link is closed")
        if self._peer is not None:
            self._peer.deliver(bytes(data))

    async def send(self, data: bytes) -> None:
        """Send one datagram to the other end."""
        self.send_nowait(data)

    def recv_nowait(self) -> bytes | None:
        """The next queued datagram, or ``None`` if there is none yet."""
        if self._queue:
            data = self._queue.popleft()
            if not self._queue:
                self._ready.clear()
            return data
        if self._closed:
            raise ConnectionError("memory link is closed")
        return None

    async def recv(self) -> bytes:
        """Wait for and return the next datagram.

        Raises:
            ConnectionError: the link was closed and nothing is left to read.
        """
        while True:
            data = self.recv_nowait()
            if data is not None:
                return data
            await self._ready.wait()

    def close(self) -> None:
        """Close both ends; pending ``recv`` calls raise :class:`ConnectionError`."""
        for end in (self, self._peer):
            if end is not None and not end._closed:
                end._closed = True
                end._ready.set()


class MemoryDatagramPair:
    """Two connected in-memory datagram ends, like ``socket.socketpair`` for UDP.

    ``app`` goes to the application's driver (``async send(bytes)`` / ``async recv()``), ``sim``
    is attached to a :class:`CoreEndpoint` (see ``SimRunner.memory_link``).
    """

    def __init__(self, maxsize: int = 4096) -> None:
        self.app = MemoryDatagramEnd(maxsize)
        self.sim = MemoryDatagramEnd(maxsize)
        self.app._peer = self.sim
        self.sim._peer = self.app


class UdpCoreServer(asyncio.DatagramProtocol):
    """UDP server for one endpoint: learns clients from what they send, pushes to fixed targets.

    Args:
        endpoint: the core endpoint.
        clock: time source for peer expiry.
        peer_timeout: a client silent for this long stops getting datagrams.
        targets: ``(host, port)`` the server always sends to (``udpout`` links).
    """

    def __init__(
        self,
        endpoint: CoreEndpoint,
        clock: Clock,
        *,
        peer_timeout: float = 10.0,
        targets: tuple[tuple[str, int], ...] = (),
    ) -> None:
        self._endpoint = endpoint
        self._clock = clock
        self._peer_timeout = peer_timeout
        self._targets = targets
        self._peers: dict[tuple[str, int], float] = {}
        self._transport: asyncio.DatagramTransport | None = None
        #: Send errors (e.g. ICMP port unreachable on a vanished client).
        self.errors = 0

    @property
    def address(self) -> tuple[str, int] | None:
        """The bound (host, port), once listening."""
        if self._transport is None:
            return None
        host, port = self._transport.get_extra_info("sockname")[:2]
        return str(host), int(port)

    def connection_made(self, transport: asyncio.BaseTransport) -> None:  # noqa: D102
        # CPython's selector datagram transport does not subclass DatagramTransport
        self._transport = cast(asyncio.DatagramTransport, transport)
        self._endpoint.attach(self)

    def connection_lost(self, exc: Exception | None) -> None:  # noqa: D102
        self._endpoint.detach(self)
        self._transport = None

    def datagram_received(self, data: bytes, addr: tuple[str | int, int]) -> None:  # noqa: D102
        peer = (str(addr[0]), int(addr[1]))
        self._peers[peer] = self._clock.now()
        self._endpoint.receive(data, peer)

    def error_received(self, exc: Exception) -> None:  # noqa: D102
        self.errors += 1

    def deliver(self, data: bytes) -> None:
        """Send ``data`` to every live client and every fixed target."""
        if self._transport is None:
            return
        now = self._clock.now()
        stale = [p for p, seen in self._peers.items() if now - seen > self._peer_timeout]
        for p in stale:
            del self._peers[p]
            self._endpoint.forget(p)
        # a udpin listener that answered is both a target and a peer: send once
        for peer in dict.fromkeys((*self._targets, *self._peers)):
            self._transport.sendto(data, peer)

    def close(self) -> None:
        """Close the socket."""
        if self._transport is not None:
            self._transport.close()


class _TcpConnection(asyncio.Protocol):
    # one accepted client; reads feed the core, the core's output is written back
    _HIGH_WATER = 1 << 20

    def __init__(self, endpoint: CoreEndpoint, server: TcpCoreServer) -> None:
        self._endpoint = endpoint
        self._server = server
        self._transport: asyncio.Transport | None = None

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        assert isinstance(transport, asyncio.Transport)
        self._transport = transport
        self._server.connections.add(self)
        self._endpoint.attach(self)

    def connection_lost(self, exc: Exception | None) -> None:
        self._endpoint.detach(self)
        self._endpoint.forget(self)
        self._server.connections.discard(self)
        self._transport = None

    def data_received(self, data: bytes) -> None:
        self._endpoint.receive(data, self)

    def deliver(self, data: bytes) -> None:
        t = self._transport
        # a client that does not read loses data rather than growing our memory
        if t is not None and t.get_write_buffer_size() < self._HIGH_WATER:
            t.write(data)

    def close(self) -> None:
        if self._transport is not None:
            self._transport.close()


class TcpCoreServer:
    """TCP server for one endpoint (SITL-style MAVLink on 5760); a stream per client.

    Args:
        endpoint: the core endpoint.
    """

    def __init__(self, endpoint: CoreEndpoint) -> None:
        self._endpoint = endpoint
        self._server: asyncio.Server | None = None
        self.connections: set[_TcpConnection] = set()

    async def start(self, host: str, port: int) -> None:
        """Bind and start accepting."""
        loop = asyncio.get_running_loop()
        self._server = await loop.create_server(
            lambda: _TcpConnection(self._endpoint, self), host, port
        )

    @property
    def address(self) -> tuple[str, int] | None:
        """The bound (host, port), once listening."""
        if self._server is None or not self._server.sockets:
            return None
        host, port = self._server.sockets[0].getsockname()[:2]
        return str(host), int(port)

    async def close(self) -> None:
        """Stop accepting, drop every client and wait until the server is closed."""
        if self._server is None:
            return
        self._server.close()
        for conn in list(self.connections):
            conn.close()
        await self._server.wait_closed()
        self._server = None
