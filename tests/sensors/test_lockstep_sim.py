"""Drivers in lockstep with the simulator: virtual clock, in-memory datagram links."""

from __future__ import annotations

import asyncio
import math

from rovapp.bus import Bus
from rovapp.clock import VirtualClock
from rovapp.messages import Topics
from rovapp.plugins import PluginContext
from rovapp.sensors.links import LINK_OPENER_SERVICE, datagram_opener
from rovapp.sensors.ping1d import Ping1DConfig, Ping1DDriver
from rovapp.sensors.ping360 import Ping360Config, Ping360Driver
from rovapp.sim.config import SimConfig
from rovapp.sim.runner import SimRunner
from tests.sensors.helpers import advance, running


async def test_ping_drivers_in_lockstep_with_the_simulator() -> None:
    clock = VirtualClock()
    runner = SimRunner(SimConfig(), clock, serve=False)
    opener = datagram_opener(
        {
            "udp:127.0.0.1:9090": lambda: runner.memory_link("ping1d"),
            "udp:127.0.0.1:9092": lambda: runner.memory_link("ping360"),
        }
    )
    bus = Bus(clock)
    services = {LINK_OPENER_SERVICE: opener}
    echo = Ping1DDriver(Ping1DConfig(), PluginContext("echo", bus, clock, services=services))
    sonar = Ping360Driver(Ping360Config(), PluginContext("sonar", bus, clock, services=services))
    ranges = bus.queue(Topics.PING1D, "t", maxsize=100)
    scans = bus.queue(Topics.SONAR, "t", maxsize=100)
    sim_ready = asyncio.Event()
    sim = asyncio.create_task(runner.run(sim_ready), name="test.sim")
    try:
        async with running(echo) as echo_ready, running(sonar) as sonar_ready:
            await advance(clock, 2.0)
            assert echo_ready.is_set() and sonar_ready.is_set()
    finally:
        runner.stop()
        await clock.advance(0.1)
        await sim
    r = list(iter(ranges.poll, None))
    s = list(iter(scans.poll, None))
    assert 18 <= len(r) <= 21  # 10 Hz for 2 s
    assert 8 <= len(s) <= 11  # 5 Hz
    # the Ping1D (0.17 m to port of the centre line) and the sonar's perpendicular beam (on the
    # centre line) look at the same wall, so the sonar reads about 0.17 m more
    d1 = r[-1].distance_m
    d360 = s[-1].ranges_m[0]
    assert math.isfinite(d360) and abs((d360 - d1) - 0.17) < 0.05, (d1, d360)
