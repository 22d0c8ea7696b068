"""Transports: in-memory datagram pairs, UDP push targets and peers, TCP streams."""

from __future__ import annotations

import asyncio
from collections.abc import Hashable

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from rovapp.clock import VirtualClock
from rovapp.sim.endpoints_config import AutopilotSettings, EndpointsConfig
from rovapp.sim.transports import CoreEndpoint, MemoryDatagramPair, UdpCoreServer
from tests.sim_endpoints.realtime import realtime_sim


class EchoCore:
    """A core that answers every datagram with its upper-case text and a tick counter."""

    def __init__(self) -> None:
        self.out: list[bytes] = []
        self.links: list[Hashable] = []
        self.forgotten: list[Hashable] = []

    def feed(self, data: bytes, now: float, link: Hashable = None) -> None:
        self.links.append(link)
        self.out.append(data.upper())

    def tick(self, now: float) -> None:
        self.out.append(b"tick")

    def drain(self) -> list[bytes]:
        out, self.out = self.out, []
        return out

    def forget(self, link: Hashable) -> None:
        self.forgotten.append(link)


async def test_memory_pair_delivers_in_order_drops_oldest_and_closes() -> None:
    pair = MemoryDatagramPair(maxsize=3)
    for i in range(5):
        await pair.sim.send(b"%d" % i)
    assert pair.app.dropped == 2
    assert [await pair.app.recv() for _ in range(3)] == [b"2", b"3", b"4"]
    assert pair.app.recv_nowait() is None
    # a recv already waiting is woken by the close
    asyncio.get_running_loop().call_soon(pair.sim.close)
    with pytest.raises(ConnectionError):
        await pair.app.recv()
    with pytest.raises(ConnectionError):
        await pair.app.send(b"x")


async def test_endpoint_fans_out_to_every_sink_and_tags_links() -> None:
    core = EchoCore()
    endpoint = CoreEndpoint("echo", core, VirtualClock())
    a, b = MemoryDatagramPair(), MemoryDatagramPair()
    for pair in (a, b):
        pair.sim.set_handler(lambda data, p=pair: endpoint.receive(data, p))
        endpoint.attach(pair.app)  # sink: deliver straight into the app end's queue
    a.app.send_nowait(b"hi")
    assert a.app.recv_nowait() == b"HI" and b.app.recv_nowait() == b"HI"
    core.tick(0.0)
    endpoint.flush()
    assert a.app.recv_nowait() == b"tick" and b.app.recv_nowait() == b"tick"
    assert core.links == [a]
    assert (endpoint.rx, endpoint.tx) == (1, 2)


class _Listener(asyncio.DatagramProtocol):
    def __init__(self) -> None:
        self.got: asyncio.Queue[tuple[bytes, tuple[str, int]]] = asyncio.Queue()
        self.transport: asyncio.DatagramTransport | None = None

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        self.transport = transport  # type: ignore[assignment]

    def datagram_received(self, data: bytes, addr: tuple[str, int]) -> None:
        self.got.put_nowait((data, addr))


async def test_udp_pushes_to_a_listener_that_never_spoke() -> None:
    loop = asyncio.get_running_loop()
    transport, listener = await loop.create_datagram_endpoint(
        _Listener, local_addr=("127.0.0.1", 0)
    )
    port = transport.get_extra_info("sockname")[1]
    endpoints = EndpointsConfig(
        mavlink_udp_port=0,
        mavlink_udp_out=(f"127.0.0.1:{port}",),
        mavlink_tcp_port=None,
        ping1d_port=None,
        ping360_port=None,
        autopilot=AutopilotSettings(boot_time=0.0),
    )
    try:
        async with realtime_sim(endpoints) as runner:
            server_addr = runner.addresses["mavlink"]
            async with asyncio.timeout(10):
                first, sender = await listener.got.get()  # the vehicle speaks first (udpin)
            assert sender == server_addr and first[0] == 0xFD  # MAVLink 2, from the server
            parser = mavlink.MAVLink(None, 255, 190)
            seen = list(parser.parse_buffer(first) or [])
            async with asyncio.timeout(10):
                while not any(m.get_type() == "HEARTBEAT" for m in seen):
                    data, _ = await listener.got.get()
                    seen += parser.parse_buffer(data) or []
            assert {m.get_srcSystem() for m in seen} == {1}
    finally:
        transport.close()


class FakeTransport:
    def __init__(self) -> None:
        self.sent: list[tuple[bytes, tuple[str, int]]] = []

    def sendto(self, data: bytes, addr: tuple[str, int]) -> None:
        self.sent.append((data, addr))

    def get_extra_info(self, name: str) -> tuple[str, int]:
        return ("127.0.0.1", 1)


def test_udp_target_that_answers_gets_each_datagram_once() -> None:
    clock = VirtualClock()
    endpoint = CoreEndpoint("echo", EchoCore(), clock)
    server = UdpCoreServer(endpoint, clock, targets=(("127.0.0.1", 14550),))
    fake = FakeTransport()
    server.connection_made(fake)  # type: ignore[arg-type]
    endpoint.flush()
    server.deliver(b"push")
    server.datagram_received(b"x", ("127.0.0.1", 14550))  # the udpin listener answers
    server.datagram_received(b"y", ("127.0.0.1", 6000))  # and a udpout client appears
    assert fake.sent == [
        (b"push", ("127.0.0.1", 14550)),
        (b"X", ("127.0.0.1", 14550)),
        (b"Y", ("127.0.0.1", 14550)),
        (b"Y", ("127.0.0.1", 6000)),
    ]


async def test_udp_peers_expire() -> None:
    core = EchoCore()
    clock = VirtualClock()
    server = UdpCoreServer(CoreEndpoint("echo", core, clock), clock, peer_timeout=1.0)
    fake = FakeTransport()
    sent = fake.sent
    server.connection_made(fake)  # type: ignore[arg-type]
    server.datagram_received(b"a", ("127.0.0.1", 5000))
    assert sent == [(b"A", ("127.0.0.1", 5000))]
    await clock.advance(2.0)
    server.deliver(b"late")
    assert sent == [(b"A", ("127.0.0.1", 5000))]
    assert core.forgotten == [("127.0.0.1", 5000)]  # its parser state is dropped too
