"""Transports over real loopback sockets, and the link against the simulator's servers."""

from __future__ import annotations

import asyncio
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager

import pytest

from rovapp.bus import Bus
from rovapp.clock import WallClock
from rovapp.errors import UsageError
from rovapp.sim.config import SimConfig
from rovapp.sim.endpoints_config import EndpointsConfig
from rovapp.sim.runner import SimRunner
from rovapp.vehicle import VehicleConfig, VehicleLink
from rovapp.vehicle.transports import (
    Endpoint,
    TransportClosedError,
    UdpTransport,
    memory_pair,
    open_transport,
    parse_uri,
)


def test_parse_uri() -> None:
    assert parse_uri("udpin:0.0.0.0:14550") == Endpoint("udpin", "0.0.0.0", 14550)
    assert parse_uri("serial:/dev/ttyACM0:115200") == Endpoint("serial", "/dev/ttyACM0", 115200)
    assert str(parse_uri("tcp:127.0.0.1:5760")) == "tcp:127.0.0.1:5760"
    for bad in ("udp:1.2.3.4:1", "tcp:host", "udpout::14550", "tcp:h:99999", "udpin:h:x"):
        with pytest.raises(UsageError):
            parse_uri(bad)


async def test_udpout_sends_first_and_udpin_replies_to_the_sender() -> None:
    server = await UdpTransport.open(parse_uri("udpin:127.0.0.1:0"))
    await server.send(b"nobody to send to yet")
    assert server.dropped_sends == 1
    host, port = server.local_address
    client = await open_transport(f"udpout:{host}:{port}")
    try:
        await client.send(b"hello")
        assert await asyncio.wait_for(server.recv(), 5) == b"hello"
        await server.send(b"reply")
        assert await asyncio.wait_for(client.recv(), 5) == b"reply"
    finally:
        await client.aclose()
        await server.aclose()
    with pytest.raises(TransportClosedError):
        await server.recv()


async def test_memory_pair_close_wakes_the_reader() -> None:
    a, b = memory_pair()
    reader = asyncio.create_task(a.recv())
    await asyncio.sleep(0)
    await a.aclose()
    with pytest.raises(TransportClosedError):
        await reader
    await b.send(b"into a closed end")  # dropped, as on a closed socket


@asynccontextmanager
async def served_sim() -> AsyncIterator[SimRunner]:
    endpoints = EndpointsConfig(
        mavlink_udp_port=0, mavlink_tcp_port=0, ping1d_port=None, ping360_port=None
    )
    runner = SimRunner(SimConfig(), WallClock(), endpoints=endpoints)
    ready = asyncio.Event()
    task = asyncio.create_task(runner.run(ready), name="test.sim")
    await asyncio.wait_for(ready.wait(), 10)
    try:
        yield runner
    finally:
        runner.stop()
        await asyncio.wait_for(task, 10)


@pytest.mark.parametrize("kind", ["udpout", "tcp"])
async def test_link_against_the_simulator_over_real_sockets(kind: str) -> None:
    async with served_sim() as runner:
        host, port = runner.addresses["mavlink" if kind == "udpout" else "mavlink_tcp"]
        clock = WallClock()
        config = VehicleConfig(connection=f"{kind}:{host}:{port}", streams={"ATTITUDE": 20.0})
        async with VehicleLink(config, Bus(clock), clock) as link:
            state = await link.wait_heartbeat(10.0)
            assert state.mode == "MANUAL"
            await link.set_mode("ALT_HOLD")
            assert link.status().mode == "ALT_HOLD"
            assert await link.request_streams() == {"ATTITUDE": 0}
            await link.send_rc_override([1500, 1500, 1600, 1500, 1500, 1500, 1500, 1500])
            # A command round trip after it: on an ordered loopback the override is in by then.
            assert await link.request_streams() == {"ATTITUDE": 0}
            assert runner.autopilot.channels(clock.now())[2] == 1600
        assert runner.autopilot.ignored_inputs == 0


async def test_crash_cancels_link_and_output_together_over_udp_and_still_disarms() -> None:
    # The link owns (and closes) its UDP socket here; cancelled in the same step as the output
    # stage, the stage's neutral frames and disarm must still leave before the socket closes.
    from rovapp.messages import FusedCommand, Topics
    from rovapp.vehicle import OutputStage

    async with served_sim() as runner:
        host, port = runner.addresses["mavlink"]
        clock = WallClock()
        bus = Bus(clock)
        config = VehicleConfig(connection=f"udpout:{host}:{port}", streams={})
        link = VehicleLink(config, bus, clock)
        ready = asyncio.Event()
        link_task = asyncio.create_task(link.run(ready), name=link.name)
        await asyncio.wait_for(ready.wait(), 10)
        await asyncio.wait_for(link.arm(), 15)  # through the emulator's ~2 s boot refusal
        stage = OutputStage(link, bus, clock, config.output)
        stage_ready = asyncio.Event()
        stage_task = asyncio.create_task(stage.run(stage_ready), name=stage.name)
        await stage_ready.wait()
        bus.publish(Topics.FUSED, FusedCommand(clock.now(), yaw=0.5))
        assert await link.request_streams() == {}  # (nothing configured) - a scheduling point
        link_task.cancel()
        stage_task.cancel()
        await asyncio.wait_for(asyncio.gather(link_task, stage_task, return_exceptions=True), 10)
        assert not runner.autopilot.armed
        assert runner.autopilot.channels(clock.now()) == [1500] * 8


async def test_serial_transport_over_a_pty() -> None:
    import os
    import pty

    master, slave = pty.openpty()
    try:
        transport = await open_transport(f"serial:{os.ttyname(slave)}:115200")
        loop = asyncio.get_running_loop()
        await transport.send(b"\xfd\x09frame")
        assert await loop.run_in_executor(None, os.read, master, 64) == b"\xfd\x09frame"
        os.write(master, b"\xfd\x1creply")
        assert await asyncio.wait_for(transport.recv(), 5) == b"\xfd\x1creply"
        await transport.aclose()
        with pytest.raises(TransportClosedError):
            await transport.recv()
    finally:
        os.close(master)
        os.close(slave)
