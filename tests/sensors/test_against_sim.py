"""Drivers against the simulator's real wire endpoints (UDP on loopback, ephemeral ports).

Wall-clock runs: each wait is on an event (first reading, next reading) bounded by a generous
``asyncio.timeout`` that only guards against a hang; nothing here measures time.
"""

from __future__ import annotations

import asyncio
import math
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager

import pytest

from rovapp.bus import Bus
from rovapp.clock import WallClock
from rovapp.messages import SensorState, Topics
from rovapp.plugins import PluginContext
from rovapp.sensors.compass_mavlink import MavlinkCompass, MavlinkCompassConfig
from rovapp.sensors.depth_mavlink import MavlinkDepth, MavlinkDepthConfig
from rovapp.sensors.ping1d import Ping1DConfig, Ping1DDriver
from rovapp.sensors.ping360 import Ping360Config, Ping360Driver
from rovapp.sim.config import SimConfig
from rovapp.sim.endpoints_config import EndpointsConfig
from rovapp.sim.runner import SimRunner
from tests.sensors.helpers import running

GUARD_S = 15.0


@asynccontextmanager
async def simulator(clock: WallClock) -> AsyncIterator[SimRunner]:
    endpoints = EndpointsConfig(
        mavlink_udp_port=0, mavlink_tcp_port=None, ping1d_port=0, ping360_port=0
    )
    runner = SimRunner(SimConfig(), clock, endpoints=endpoints)
    ready = asyncio.Event()
    task = asyncio.create_task(runner.run(ready), name="test.sim")
    try:
        async with asyncio.timeout(GUARD_S):
            await ready.wait()
        yield runner
    finally:
        runner.stop()
        async with asyncio.timeout(GUARD_S):
            await task


def uri(runner: SimRunner, name: str) -> str:
    host, port = runner.addresses[name]
    return f"udp:{host}:{port}"


async def test_ping1d_against_sim_udp_endpoint() -> None:
    clock = WallClock()
    async with simulator(clock) as sim:
        bus = Bus(clock)
        driver = Ping1DDriver(
            Ping1DConfig(connect=uri(sim, "ping1d")), PluginContext("echo", bus, clock)
        )
        sub = bus.queue(Topics.PING1D, "t", maxsize=100)
        async with running(driver) as ready:
            async with asyncio.timeout(GUARD_S):
                await ready.wait()
                readings = [await sub.get() for _ in range(5)]
            assert driver.health().state is SensorState.OK
    stamps = [r.stamp for r in readings]
    assert stamps == sorted(stamps) and len(set(stamps)) == 5
    assert all(0.3 <= r.distance_m <= 5.0 and r.confidence > 0 for r in readings)


async def test_ping360_against_sim_udp_endpoint() -> None:
    clock = WallClock()
    async with simulator(clock) as sim:
        bus = Bus(clock)
        driver = Ping360Driver(
            Ping360Config(connect=uri(sim, "ping360")), PluginContext("sonar", bus, clock)
        )
        sub = bus.queue(Topics.SONAR, "t", maxsize=100)
        async with running(driver) as ready:
            async with asyncio.timeout(GUARD_S):
                await ready.wait()
                scans = [await sub.get() for _ in range(3)]
    for scan in scans:
        assert len(scan.ranges_m) == 5
        finite = [r for r in scan.ranges_m if math.isfinite(r)]
        assert finite and all(0.3 <= r <= 5.25 for r in finite)


@pytest.mark.parametrize("which", ["compass", "depth"])
async def test_mavlink_fed_drivers_against_sim_autopilot(which: str) -> None:
    from rovapp.vehicle.config import VehicleConfig
    from rovapp.vehicle.link import VehicleLink

    clock = WallClock()
    async with simulator(clock) as sim:
        bus = Bus(clock)
        host, port = sim.addresses["mavlink"]
        link = VehicleLink(VehicleConfig(connection=f"udpout:{host}:{port}"), bus, clock)
        ctx = PluginContext(which, bus, clock)
        if which == "compass":
            compass = MavlinkCompass(MavlinkCompassConfig(), ctx)
            headings = bus.queue(Topics.HEADING, "t", maxsize=100)
            async with link, running(compass) as ready, asyncio.timeout(GUARD_S):
                await ready.wait()
                got_h = [await headings.get() for _ in range(3)]
            assert all(0.0 <= h.heading_deg < 360.0 for h in got_h)
        else:
            depth = MavlinkDepth(MavlinkDepthConfig(), ctx)
            depths = bus.queue(Topics.DEPTH, "t", maxsize=100)
            async with link, running(depth) as ready, asyncio.timeout(GUARD_S):
                await ready.wait()
                got_d = [await depths.get() for _ in range(3)]
            assert all(-1.0 <= r.depth_m <= 3.6 for r in got_d)
