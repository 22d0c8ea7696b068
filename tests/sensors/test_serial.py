"""SerialLink over a pseudo-terminal: the real pyserial-asyncio-fast path, no hardware."""

from __future__ import annotations

import asyncio
import os
import random
import tty

from rovapp.bus import Bus
from rovapp.clock import WallClock
from rovapp.messages import Topics
from rovapp.plugins import PluginContext
from rovapp.sensors.compass_nmea import NmeaCompass, NmeaCompassConfig
from rovapp.sensors.links import ByteLink, open_link
from tests.sensors.helpers import nmea, running


async def test_serial_link_reads_and_writes_a_pty() -> None:
    master, slave = os.openpty()
    tty.setraw(slave)
    path = os.ttyname(slave)
    loop = asyncio.get_running_loop()
    link = await open_link(f"serial:{path}:115200")
    try:
        await link.send(b"hello")
        got = b""
        while len(got) < 5:
            got += await asyncio.wait_for(loop.run_in_executor(None, os.read, master, 64), 5)
        assert got == b"hello"
        os.write(master, b"world")
        assert await asyncio.wait_for(link.receive(), 5) == b"world"
    finally:
        await link.aclose()
        os.close(master)
        os.close(slave)


async def test_nmea_compass_over_a_pty() -> None:
    master, slave = os.openpty()
    tty.setraw(slave)
    clock = WallClock()
    bus = Bus(clock)
    config = NmeaCompassConfig(connect=f"serial:{os.ttyname(slave)}:4800")
    opened = asyncio.Event()

    async def opener(uri: str) -> ByteLink:
        link = await open_link(uri)
        opened.set()
        return link

    ctx = PluginContext("nmea", bus, clock)
    driver = NmeaCompass(config, ctx, opener=opener, rng=random.Random(0))
    sub = bus.queue(Topics.HEADING, "t")
    try:
        async with running(driver) as ready:
            async with asyncio.timeout(10):
                await opened.wait()
                os.write(master, b"noise\r\n" + nmea("HCHDT,123.4,T") + nmea("HCHDM,5.5,M"))
                await ready.wait()
                got = [await sub.get(), await sub.get()]
        assert [(h.heading_deg, h.source) for h in got] == [(123.4, "nmea.HDT"), (5.5, "nmea.HDM")]
    finally:
        os.close(master)
        os.close(slave)
