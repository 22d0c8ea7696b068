"""Sensor-driver benchmark: CPU share of four drivers at nominal rates, and parser throughput.

Run: ``.venv/bin/python bench/bench_sensors.py [--seconds 10]`` (prints figures; no pass/fail).
Target (issue 5): the four drivers together < 2 % of one core.

The drivers run on the wall clock against byte fakes that answer each request at once with a
pre-encoded reply (Ping1D ``distance`` at 10 Hz; a five-angle Ping360 sector of 1200-sample
profiles every 0.2 s, i.e. 25 profiles/s; ATTITUDE at 25 Hz and SCALED_PRESSURE2 at 10 Hz
published on the bus as the vehicle link would). CPU share = process CPU time / wall time, so
the figure includes the fakes, the event loop and the telemetry publisher: an upper bound.
"""

from __future__ import annotations

import argparse
import asyncio
import platform
import time

import numpy as np
from brping import definitions as d

from rovapp.bus import Bus
from rovapp.clock import WallClock
from rovapp.messages import MavlinkTelemetry, Topics
from rovapp.plugins import PluginContext
from rovapp.sensors.compass_mavlink import MavlinkCompass, MavlinkCompassConfig
from rovapp.sensors.compass_nmea import NmeaCompass, NmeaCompassConfig, NmeaLineSplitter
from rovapp.sensors.depth_mavlink import MavlinkDepth, MavlinkDepthConfig
from rovapp.sensors.fakes import (
    DATASHEET_D1,
    DATASHEET_D2,
    DATASHEET_PROM,
    FakeByteLink,
    FakeOpener,
)
from rovapp.sensors.health import HealthTracker
from rovapp.sensors.ms5837 import Calibration, compensate
from rovapp.sensors.ping1d import Ping1DConfig, Ping1DDriver
from rovapp.sensors.ping360 import Ping360Config, Ping360Driver
from rovapp.sensors.ping_client import PingClient
from rovapp.sensors.sonar_detector import DetectorConfig, detect_wall
from rovapp.sim.ping_devices import PING1D_DEFINITIONS, PING360_DEFINITIONS, encode_message


def ping1d_reply(sent: bytes) -> list[bytes]:
    msg_id = int.from_bytes(sent[4:6], "little")
    if msg_id == d.COMMON_GENERAL_REQUEST:
        return [_DISTANCE]
    return [encode_message(PING1D_DEFINITIONS, d.COMMON_ACK, {"acked_id": msg_id}, src=1)]


_DISTANCE = encode_message(
    PING1D_DEFINITIONS,
    d.PING1D_DISTANCE,
    {
        "distance": 2345,
        "confidence": 90,
        "transmit_duration": 100,
        "ping_number": 1,
        "scan_start": 0,
        "scan_length": 5000,
        "gain_setting": 0,
    },
    src=1,
)


def profile(n: int = 1200, wall_index: int = 300, seed: int = 0) -> bytes:
    rng = np.random.default_rng(seed)
    i = np.arange(n)
    x = rng.normal(20, 4, n) + 180 * np.exp(-0.5 * ((i - wall_index) / 2.0) ** 2)
    x[:30] = 250
    return bytes(np.clip(x, 0, 255).astype(np.uint8).tobytes())


def ping360_reply(sent: bytes) -> list[bytes]:
    angle, period = int.from_bytes(sent[10:12], "little"), int.from_bytes(sent[14:16], "little")
    fields = {
        "mode": 1,
        "gain_setting": 0,
        "angle": angle,
        "transmit_duration": 50,
        "sample_period": period,
        "transmit_frequency": 750,
        "number_of_samples": 1200,
        "data": _PROFILE,
    }
    return [encode_message(PING360_DEFINITIONS, d.PING360_DEVICE_DATA, fields, src=2)]


_PROFILE = profile()


async def telemetry(
    bus: Bus, clock: WallClock, name: str, hz: float, fields: dict[str, float]
) -> None:
    next_t = clock.now()
    while True:
        next_t += 1.0 / hz
        await clock.sleep_until(next_t)
        bus.publish(Topics.TELEMETRY, MavlinkTelemetry(clock.now(), name, fields))


async def _measure(seconds: float, with_drivers: bool) -> tuple[float, dict[str, float]]:
    clock = WallClock()
    bus = Bus(clock)
    drivers: list[object] = []
    if with_drivers:
        drivers = [
            Ping1DDriver(
                Ping1DConfig(),
                PluginContext("ping1d", bus, clock),
                opener=FakeOpener(factory=lambda: FakeByteLink(ping1d_reply)),
            ),
            Ping360Driver(
                Ping360Config(),
                PluginContext("ping360", bus, clock),
                opener=FakeOpener(factory=lambda: FakeByteLink(ping360_reply)),
            ),
            MavlinkCompass(MavlinkCompassConfig(), PluginContext("compass", bus, clock)),
            MavlinkDepth(MavlinkDepthConfig(), PluginContext("depth", bus, clock)),
        ]
    topics = (Topics.PING1D, Topics.SONAR, Topics.HEADING, Topics.DEPTH)
    counts = {t.name: bus.queue(t, "bench", maxsize=10_000) for t in topics}
    attitude = {"roll": 0.0, "pitch": 0.0, "yaw": 1.0}
    pressure = {"press_abs": 1200.0, "temperature": 1500.0}
    async with asyncio.TaskGroup() as tg:
        tasks = [
            tg.create_task(drv.run(asyncio.Event()), name=f"bench.{drv.name}")  # type: ignore[attr-defined]
            for drv in drivers
        ]
        tasks.append(
            tg.create_task(telemetry(bus, clock, "ATTITUDE", 25.0, attitude), name="bench.att")
        )
        tasks.append(
            tg.create_task(
                telemetry(bus, clock, "SCALED_PRESSURE2", 10.0, pressure), name="bench.press"
            )
        )
        await clock.sleep(1.0)  # warm-up: imports, first sessions
        for q in counts.values():
            while q.poll() is not None:
                pass
        cpu0, wall0 = time.process_time(), time.perf_counter()
        await clock.sleep(seconds)
        cpu, wall = time.process_time() - cpu0, time.perf_counter() - wall0
        for task in tasks:
            task.cancel()
    return cpu / wall, {name: q.pending / wall for name, q in counts.items()}


async def cpu_share(seconds: float) -> None:
    base, _ = await _measure(seconds, with_drivers=False)
    total, rates = await _measure(seconds, with_drivers=True)
    print(f"drivers at nominal rates, {seconds:.0f} s wall each run:")
    for name, hz in rates.items():
        print(f"  {name:16s} {hz:6.1f} msg/s")
    print(f"  CPU, telemetry publisher and event loop only: {100 * base:.2f} % of one core")
    print(f"  CPU, with the four drivers:                   {100 * total:.2f} % of one core")
    print(
        f"  CPU share of the four drivers:                {100 * (total - base):.2f} %"
        " (target < 2 %)"
    )


def throughput() -> None:
    clock = WallClock()
    bus = Bus(clock)
    client = PingClient(FakeByteLink(), PING1D_DEFINITIONS, clock, HealthTracker("b", bus, clock))
    stream = _DISTANCE * 2000
    t0 = time.perf_counter()
    for i in range(0, len(stream), 512):
        client.feed(stream[i : i + 512])
    dt = time.perf_counter() - t0
    print(f"Ping1D distance frames: {2000 / dt:,.0f} frames/s, {len(stream) / dt / 1e6:.2f} MB/s")
    client360 = PingClient(
        FakeByteLink(), PING360_DEFINITIONS, clock, HealthTracker("b", bus, clock)
    )
    frame = ping360_reply(bytes(16))[0]
    stream = frame * 500
    t0 = time.perf_counter()
    for i in range(0, len(stream), 4096):
        client360.feed(stream[i : i + 4096])
    dt = time.perf_counter() - t0
    print(
        f"Ping360 1200-sample frames: {500 / dt:,.0f} frames/s, {len(stream) / dt / 1e6:.2f} MB/s"
    )
    noisy = (b"\x00\xffBR\x10" * 40 + _DISTANCE) * 500
    t0 = time.perf_counter()
    for i in range(0, len(noisy), 512):
        client.feed(noisy[i : i + 512])
    dt = time.perf_counter() - t0
    print(
        f"Ping1D frames in 200 B of garbage each: {500 / dt:,.0f} frames/s, "
        f"{len(noisy) / dt / 1e6:.2f} MB/s"
    )
    cfg = DetectorConfig()
    t0 = time.perf_counter()
    for _ in range(2000):
        detect_wall(_PROFILE, 222, 1500.0, cfg)
    dt = time.perf_counter() - t0
    print(
        f"wall detector, 1200 samples: {2000 / dt:,.0f} profiles/s ({1e6 * dt / 2000:.0f} µs each)"
    )
    line = b"$HCHDT,45.0,T*18\r\n"
    splitter = NmeaLineSplitter()
    compass = NmeaCompass(NmeaCompassConfig(), PluginContext("n", bus, clock))
    t0 = time.perf_counter()
    for _ in range(20_000):
        for text in splitter.feed(line):
            compass.handle_line(text, 0.0)
    dt = time.perf_counter() - t0
    print(f"NMEA HDT split+parse+publish: {20_000 / dt:,.0f} sentences/s")
    cal = Calibration.from_prom(DATASHEET_PROM)
    t0 = time.perf_counter()
    for _ in range(100_000):
        compensate(cal, DATASHEET_D1, DATASHEET_D2)
    dt = time.perf_counter() - t0
    print(f"MS5837 compensation: {100_000 / dt:,.0f} conversions/s")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--seconds", type=float, default=10.0, help="measured wall time")
    args = parser.parse_args()
    print(f"{platform.python_implementation()} {platform.python_version()} on {platform.machine()}")
    throughput()
    asyncio.run(cpu_share(args.seconds))


if __name__ == "__main__":
    main()
