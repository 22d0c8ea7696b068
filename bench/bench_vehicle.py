"""Vehicle-link costs: encode+send per RC override cycle, the MAVSDK backend's conversion per
message, and a UDP loopback command round trip (pymavlink and MAVSDK backends).

Run: .venv/bin/python bench/bench_vehicle.py [--cycles N] [--round-trips N]
"""

from __future__ import annotations

import argparse
import asyncio
import statistics
import time

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from rovapp.bus import Bus
from rovapp.clock import WallClock
from rovapp.messages import FusedCommand
from rovapp.sim.config import SimConfig
from rovapp.sim.endpoints_config import EndpointsConfig
from rovapp.sim.runner import SimRunner
from rovapp.vehicle import VehicleConfig
from rovapp.vehicle.config import OutputConfig
from rovapp.vehicle.fakes import FakeArduSub
from rovapp.vehicle.mavsdk_codec import DirectMessage, FrameEncoder, decode_frames
from rovapp.vehicle.output import command_to_channels
from rovapp.vehicle.service import open_link
from rovapp.vehicle.session import MavlinkSession
from rovapp.vehicle.transports import UdpTransport, memory_pair, open_transport, parse_uri


async def bench_cycle(cycles: int) -> None:
    cfg = OutputConfig()
    session = MavlinkSession()
    cmd = FusedCommand(0.0, surge=0.4, sway=-0.2, heave=0.1, yaw=0.3)
    t0 = time.perf_counter()
    for _ in range(cycles):
        session.rc_override(command_to_channels(cmd, cfg))
    encode = (time.perf_counter() - t0) / cycles
    app, _ = memory_pair()
    t0 = time.perf_counter()
    for _ in range(cycles):
        await app.send(session.rc_override(command_to_channels(cmd, cfg)))
    memory = (time.perf_counter() - t0) / cycles
    sink = await UdpTransport.open(parse_uri("udpin:127.0.0.1:0"))
    host, port = sink.local_address
    udp = await open_transport(f"udpout:{host}:{port}")
    t0 = time.perf_counter()
    for _ in range(cycles):
        await udp.send(session.rc_override(command_to_channels(cmd, cfg)))
    udp_cost = (time.perf_counter() - t0) / cycles
    await udp.aclose()
    await sink.aclose()
    print(f"RC override cycle, map + encode:            {encode * 1e6:8.1f} µs")
    print(f"RC override cycle, map + encode + memory:   {memory * 1e6:8.1f} µs")
    print(f"RC override cycle, map + encode + UDP send: {udp_cost * 1e6:8.1f} µs")
    print(f"  (at 20 Hz: {udp_cost * 20 * 100:.3f} % of one core)")


def bench_mavsdk_codec(n: int) -> None:
    """What the MAVSDK backend adds per message: JSON -> frame in, frame -> JSON out."""
    session = MavlinkSession()
    attitude = DirectMessage(
        "ATTITUDE",
        1,
        1,
        0,
        0,
        '{"message_id":30,"message_name":"ATTITUDE","pitch":0.01,"pitchspeed":0.0,"roll":0.0,'
        '"rollspeed":0.0,"time_boot_ms":1108,"yaw":0.0106,"yawspeed":0.0}',
    )
    encoder = FrameEncoder()
    t0 = time.perf_counter()
    for _ in range(n):
        session.receive(encoder.frame(attitude), 0.0)
    rx = (time.perf_counter() - t0) / n
    parser = mavlink.MAVLink(None)
    frame = session.rc_override([1500, 1500, 1600, 1500, 1600, 1500, 1500, 1500])
    t0 = time.perf_counter()
    for _ in range(n):
        decode_frames(parser, frame)
    tx = (time.perf_counter() - t0) / n
    print(f"MAVSDK in:  JSON -> frame + session parse:    {rx * 1e6:8.1f} µs a message")
    print(f"MAVSDK out: frame -> JSON (RC override):      {tx * 1e6:8.1f} µs a frame")


async def time_commands(connection: str, n: int, backend: str = "pymavlink") -> list[float]:
    clock = WallClock()
    config = VehicleConfig(backend=backend, connection=connection, streams={})  # type: ignore[arg-type]
    samples = []
    async with open_link(config, Bus(clock), clock) as link:
        await link.wait_heartbeat(5.0)
        for i in range(n):
            t0 = time.perf_counter()
            await link.command(
                "bench", 511, lambda c, i=i: link.session.set_message_interval(30, 10.0 + i % 5, c)
            )
            samples.append(time.perf_counter() - t0)
    return sorted(samples)


def report(what: str, samples: list[float]) -> None:
    print(
        f"{what} (n={len(samples)}): median {statistics.median(samples) * 1e6:.0f} µs, "
        f"p95 {samples[int(0.95 * len(samples))] * 1e6:.0f} µs, max {samples[-1] * 1e6:.0f} µs"
    )


async def bench_round_trip(n: int) -> None:
    clock = WallClock()
    server = await UdpTransport.open(parse_uri("udpin:127.0.0.1:0"))
    host, port = server.local_address
    fake_task = asyncio.create_task(FakeArduSub().serve(server, clock), name="bench.fake")
    samples = await time_commands(f"udpout:{host}:{port}", n)
    fake_task.cancel()
    await asyncio.gather(fake_task, return_exceptions=True)
    await server.aclose()
    report("UDP loopback COMMAND_LONG -> COMMAND_ACK, FakeArduSub", samples)

    endpoints = EndpointsConfig(
        mavlink_udp_port=0, mavlink_tcp_port=None, ping1d_port=None, ping360_port=None
    )
    runner = SimRunner(SimConfig(), clock, endpoints=endpoints)
    ready = asyncio.Event()
    sim_task = asyncio.create_task(runner.run(ready), name="bench.sim")
    await ready.wait()
    host, port = runner.addresses["mavlink"]
    samples = await time_commands(f"udpout:{host}:{port}", n)
    report("UDP loopback COMMAND_LONG -> COMMAND_ACK, rovapp sim (real time)", samples)
    samples = await time_commands(f"udpout:{host}:{port}", n, backend="mavsdk")
    report("  the same through the MAVSDK backend", samples)
    runner.stop()
    await sim_task


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--cycles", type=int, default=20000, help="override cycles to time")
    parser.add_argument("--round-trips", type=int, default=500, help="commands to time")
    args = parser.parse_args()

    async def run() -> None:
        await bench_cycle(args.cycles)
        bench_mavsdk_codec(args.cycles)
        await bench_round_trip(args.round_trips)

    asyncio.run(run())


if __name__ == "__main__":
    main()
