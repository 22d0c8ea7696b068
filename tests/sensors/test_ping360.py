from __future__ import annotations

import math
import random

import numpy as np
import pytest
from brping import definitions as d

from rovapp.clock import VirtualClock
from rovapp.messages import SensorState, Topics
from rovapp.sensors.fakes import ChunkResponder, DeviceCoreLink, FakeByteLink, FakeOpener
from rovapp.sensors.ping360 import Ping360Config, Ping360Driver, head_gradians
from rovapp.sensors.sonar_detector import (
    DetectorConfig,
    detect_wall,
    sample_period_for_range,
    sample_spacing_m,
    transmit_duration_us,
)
from rovapp.sim.ping_devices import PING360_DEFINITIONS, Ping360Device, encode_message
from tests.sensors.helpers import WallEchoSource, advance, context, running


def test_head_angle_mapping_port_and_starboard() -> None:
    port = [head_gradians(a, side="port", mount_offset_deg=0, clockwise=True) for a in (180, 148)]
    assert port == [300, round((360 - 58) / 0.9)]  # 270° then 58° aft of the bow on port
    star = head_gradians(180, side="starboard", mount_offset_deg=0, clockwise=True)
    assert star == 100  # 90° = starboard beam
    # head zero pointing to port (offset -90) and counting anticlockwise
    assert head_gradians(180, side="port", mount_offset_deg=-90, clockwise=False) == 0
    assert head_gradians(90, side="port", mount_offset_deg=0, clockwise=True) == 0


def test_range_formulas_match_the_device_definition() -> None:
    # rov-domain §3.3 examples, c = 1500 m/s, N = 1200
    assert sample_period_for_range(2.0, 1200, 1500.0) == 89
    assert sample_period_for_range(50.0, 1200, 1500.0) == 2222
    assert sample_period_for_range(0.5, 1200, 1500.0) == 80  # clamped at the minimum
    assert 1200 * sample_spacing_m(80, 1500.0) == pytest.approx(1.8)
    assert transmit_duration_us(2222, 50.0, 1500.0) == 267


def profile_with_peak(index: float, n: int = 600, height: float = 150.0) -> bytes:
    i = np.arange(n)
    rng = np.random.default_rng(3)
    x = rng.normal(20, 3, n) + height * np.exp(-0.5 * ((i - index) / 2.0) ** 2)
    x[:5] = 250  # ringdown inside the blanking distance
    return bytes(np.clip(x, 0, 255).astype(np.uint8).tobytes())


@pytest.mark.parametrize("index", [100.0, 100.3, 250.7, 401.5])
def test_detector_refines_below_one_bin(index: float) -> None:
    found = detect_wall(profile_with_peak(index), 100, 1500.0, DetectorConfig(blanking_m=0.05))
    spacing = sample_spacing_m(100, 1500.0)
    assert found.range_m == pytest.approx(index * spacing, abs=0.25 * spacing)
    assert found.confidence > 0.9


def test_detector_takes_first_strong_return_and_ignores_blanking() -> None:
    x = np.full(600, 20, dtype=np.uint8)
    x[0:20] = 255  # ringdown
    x[200:203] = (90, 120, 90)
    x[400:403] = (200, 250, 200)  # a stronger return behind the first
    found = detect_wall(x.tobytes(), 100, 1500.0, DetectorConfig(blanking_m=0.1))
    assert found.range_m == pytest.approx(201 * sample_spacing_m(100, 1500.0))


def test_detector_reports_nothing_in_noise() -> None:
    rng = np.random.default_rng(0)
    x = np.clip(rng.normal(30, 4, 1200), 0, 255).astype(np.uint8).tobytes()
    found = detect_wall(x, 100, 1500.0, DetectorConfig())
    assert math.isnan(found.range_m) and found.confidence == 0.0


def make(
    source: WallEchoSource, **cfg: object
) -> tuple[Ping360Driver, VirtualClock, Ping360Device, DeviceCoreLink]:
    ctx = context("sonar")
    clock = ctx.clock
    assert isinstance(clock, VirtualClock)
    core = Ping360Device(source)
    link = DeviceCoreLink(core, clock)
    config = Ping360Config.model_validate(cfg)
    driver = Ping360Driver(config, ctx, opener=FakeOpener([link]), rng=random.Random(0))
    return driver, clock, core, link


async def test_sector_scan_against_simulated_head() -> None:
    source = WallEchoSource(0.65)
    driver, clock, core, _ = make(source)
    sub = driver._bus.queue(Topics.SONAR, "t", maxsize=50)
    async with running(driver) as ready:
        await advance(clock, 1.0)
        assert ready.is_set()
        assert driver.health().state is SensorState.OK
    scans = [sub.poll() for _ in range(sub.pending)]
    assert 4 <= len(scans) <= 6  # cycle_period 0.2 s
    scan = scans[-1]
    assert scan is not None
    assert scan.angles_deg == (180.0, 172.0, 164.0, 156.0, 148.0)
    expected = [source.range_for(g) for g in driver.head_angles]
    assert scan.ranges_m == pytest.approx(expected, abs=0.01)
    assert all(c > 0.5 for c in scan.confidences)
    assert source.angles[:5] == list(driver.head_angles)
    assert core.sample_period == driver.sample_period


async def test_lowpass_smooths_a_step() -> None:
    source = WallEchoSource(1.0)
    driver, clock, _, _ = make(source, lowpass={"enabled": True, "time_constant_s": 1.0})
    sub = driver._bus.latest(Topics.SONAR, "t")
    async with running(driver):
        await advance(clock, 1.0)
        source.distance_m = 2.0
        await advance(clock, 0.41)
        scan = sub.poll()
    assert scan is not None
    assert 1.05 < scan.ranges_m[0] < 1.6  # on its way from 1 m to 2 m, not there


async def test_silent_head_is_lost_and_recovers() -> None:
    source = WallEchoSource(0.65)
    ctx = context("sonar")
    clock = ctx.clock
    assert isinstance(clock, VirtualClock)
    core = Ping360Device(source)
    links: list[DeviceCoreLink] = []

    def new_link() -> DeviceCoreLink:
        links.append(DeviceCoreLink(core, clock))
        links[-1].mute = links[0].mute if len(links) > 1 else False
        return links[-1]

    cfg = Ping360Config(max_missed=2, reply_timeout_s=0.3)
    driver = Ping360Driver(cfg, ctx, opener=FakeOpener(factory=new_link), rng=random.Random(0))
    sub = ctx.bus.latest(Topics.SONAR, "t")
    async with running(driver):
        await advance(clock, 0.5)
        links[0].mute = True  # the head stops answering; reconnects hear nothing either
        await advance(clock, 4.0, step=0.05)
        assert driver.health().state is SensorState.LOST
        assert sub.poll() is not None  # the scans before the silence
        assert sub.poll() is None  # and nothing stale since
        links[0].mute = False  # the head is back
        await advance(clock, 12.0, step=0.05)
        assert driver.health().state is SensorState.OK
        assert sub.poll() is not None
    assert driver.health().timeouts >= 10
    assert driver.health().reconnects >= 1
    assert all(link.closed for link in links)


async def test_corrupt_and_truncated_profiles_are_skipped() -> None:
    cfg = Ping360Config(
        angles_deg=(180.0,), number_of_samples=600, reply_timeout_s=0.05, max_missed=10
    )
    ctx = context("sonar")
    assert isinstance(ctx.clock, VirtualClock)
    good = device_data(300, profile_with_peak(150.0))
    corrupt = bytearray(good)
    corrupt[100] ^= 0x55
    script: list[bytes | list[bytes] | None] = [bytes(corrupt), [good[:500]], None, good]
    driver = Ping360Driver(cfg, ctx, opener=FakeOpener([FakeByteLink(ChunkResponder(script))]))
    sub = ctx.bus.queue(Topics.SONAR, "t")
    async with running(driver):
        await advance(ctx.clock, 0.75)
        health = driver.health()
    assert health.bad_checksums == 1
    assert health.timeouts >= 3
    scans = list(iter(sub.poll, None))
    assert len(scans) == 1 and math.isfinite(scans[0].ranges_m[0])


def device_data(angle: int, data: bytes, *, length: int | None = None) -> bytes:
    fields = {
        "mode": 1,
        "gain_setting": 0,
        "angle": angle,
        "transmit_duration": 50,
        "sample_period": 222,
        "transmit_frequency": 750,
        "number_of_samples": len(data) if length is None else length,
        "data": data,
    }
    return encode_message(PING360_DEFINITIONS, d.PING360_DEVICE_DATA, fields, src=2)


async def test_wrong_angle_and_inconsistent_length_rejected() -> None:
    cfg = Ping360Config(angles_deg=(180.0,), number_of_samples=600, cycle_period_s=0.1)
    ctx = context("sonar")
    assert isinstance(ctx.clock, VirtualClock)
    good = profile_with_peak(150.0)
    script = [device_data(123, good), device_data(300, good, length=599), device_data(300, good)]
    link = FakeByteLink(ChunkResponder(script))
    driver = Ping360Driver(cfg, ctx, opener=FakeOpener([link]))
    sub = ctx.bus.queue(Topics.SONAR, "t")
    async with running(driver):
        await advance(ctx.clock, 0.35)
        assert driver.health().rejected == 2
    scans = [sub.poll() for _ in range(sub.pending)]
    assert len(scans) == 1 and scans[0] is not None
    assert scans[0].ranges_m[0] == pytest.approx(150 * sample_spacing_m(222, 1500.0), abs=0.01)


async def test_each_ping_sends_the_transducer_frame_for_its_angle() -> None:
    # The driver frames its five commands once per session; what goes out must still be, ping
    # after ping, exactly the transducer message for that angle (encoded here independently).
    source = WallEchoSource(0.65)
    driver, clock, _, link = make(source)
    async with running(driver):
        await advance(clock, 0.5)
    expected = {
        grad: encode_message(
            PING360_DEFINITIONS,
            d.PING360_TRANSDUCER,
            {
                "mode": 1,
                "gain_setting": driver.config.gain_setting,
                "angle": grad,
                "transmit_duration": driver.transmit_duration,
                "sample_period": driver.sample_period,
                "transmit_frequency": driver.config.transmit_frequency_khz,
                "number_of_samples": driver.config.number_of_samples,
                "transmit": 1,
                "reserved": 0,
            },
        )
        for grad in driver.head_angles
    }
    # every frame with the transducer's message id (bytes 4..5 of the header)
    pings = [f for f in link.sent if int.from_bytes(f[4:6], "little") == d.PING360_TRANSDUCER]
    assert len(pings) >= 10  # two sectors and more: the cached frames are sent again
    assert all(frame in expected.values() for frame in pings)
    order = [next(g for g, f in expected.items() if f == frame) for frame in pings]
    angles = list(driver.head_angles)
    assert order == (angles * (len(order) // 5 + 1))[: len(order)]
