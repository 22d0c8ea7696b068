from __future__ import annotations

import math
import random
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rovapp.clock import VirtualClock
from rovapp.messages import HeadingReading, MavlinkTelemetry, SensorState, Topics
from rovapp.sensors.compass_mavlink import MavlinkCompass, MavlinkCompassConfig
from rovapp.sensors.compass_nmea import NmeaCompass, NmeaCompassConfig, NmeaLineSplitter
from rovapp.sensors.fakes import FakeByteLink, FakeOpener
from tests.sensors.helpers import advance, context, nmea, running


def headings(sub: object) -> list[HeadingReading]:
    out = []
    while (m := sub.poll()) is not None:  # type: ignore[attr-defined]
        out.append(m)
    return out


def _mavlink_compass() -> tuple[Any, VirtualClock, MavlinkCompass, Any]:
    ctx = context("compass")
    clock = ctx.clock
    assert isinstance(clock, VirtualClock)
    driver = MavlinkCompass(MavlinkCompassConfig(), ctx, rng=random.Random(0))
    return ctx, clock, driver, ctx.bus.queue(Topics.HEADING, "t")


async def test_mavlink_compass_from_attitude_yaw() -> None:
    ctx, clock, driver, sub = _mavlink_compass()
    async with running(driver) as ready:
        await advance(clock, 0.05)
        for yaw in (-math.pi / 2, 0.1, 7.0):  # 7 rad is impossible: rejected
            ctx.bus.publish(
                Topics.TELEMETRY,
                MavlinkTelemetry(clock.now(), "ATTITUDE", {"roll": 0.0, "pitch": 0.0, "yaw": yaw}),
            )
            ctx.bus.publish(
                Topics.TELEMETRY, MavlinkTelemetry(clock.now(), "VFR_HUD", {"heading": 5})
            )
            await advance(clock, 0.05)
        assert ready.is_set()
        got = headings(sub)
        assert [round(h.heading_deg, 3) for h in got] == [270.0, round(math.degrees(0.1), 3)]
        assert {h.source for h in got} == {"mavlink.ATTITUDE"}
        assert driver.health().rejected == 1


async def test_mavlink_compass_vfr_hud_and_stale_rejected() -> None:
    ctx = context("compass")
    clock = ctx.clock
    assert isinstance(clock, VirtualClock)
    driver = MavlinkCompass(MavlinkCompassConfig(message="VFR_HUD", offset_deg=10), ctx)
    sub = ctx.bus.queue(Topics.HEADING, "t")
    async with running(driver):
        await advance(clock, 1.0)
        ctx.bus.publish(
            Topics.TELEMETRY, MavlinkTelemetry(clock.now(), "VFR_HUD", {"heading": 355})
        )
        ctx.bus.publish(
            Topics.TELEMETRY, MavlinkTelemetry(clock.now() - 0.9, "VFR_HUD", {"heading": 1})
        )
        await advance(clock, 0.05)
        got = headings(sub)
    assert [h.heading_deg for h in got] == [5.0]
    assert driver.health().rejected == 1


async def test_mavlink_compass_lost_when_telemetry_stops_and_back() -> None:
    ctx = context("compass")
    clock = ctx.clock
    assert isinstance(clock, VirtualClock)
    cfg = MavlinkCompassConfig(timeout_s=0.5, max_missed=2)
    driver = MavlinkCompass(cfg, ctx, rng=random.Random(0))
    sub = ctx.bus.latest(Topics.HEADING, "t")

    def send() -> None:
        msg = MavlinkTelemetry(clock.now(), "ATTITUDE", {"roll": 0.0, "pitch": 0.0, "yaw": 1.0})
        ctx.bus.publish(Topics.TELEMETRY, msg)

    async with running(driver):
        await advance(clock, 0.01)
        send()
        await advance(clock, 2.0)
        assert driver.health().state is SensorState.LOST
        assert sub.poll() is not None
        assert sub.poll() is None  # nothing republished while silent
        await advance(clock, 2.0)  # backoff, re-subscribed
        send()
        await advance(clock, 0.01)
        assert driver.health().state is SensorState.OK
        assert driver.health().reconnects >= 1


async def test_nmea_compass_sentences_checksums_and_noise() -> None:
    ctx = context("nmea")
    clock = ctx.clock
    assert isinstance(clock, VirtualClock)
    link = FakeByteLink()
    driver = NmeaCompass(NmeaCompassConfig(), ctx, opener=FakeOpener([link]))
    sub = ctx.bus.queue(Topics.HEADING, "t")
    bad = bytearray(nmea("HCHDT,45.0,T"))
    bad[8] = ord("7")  # 47.0 with the checksum of 45.0
    stream = (
        b"\x00\xffgarbage"
        + nmea("HCHDT,45.0,T")
        + bytes(bad)
        + nmea("HCHDG,98.3,1.5,W,12.6,W")
        + nmea("GPGGA,123519,4807.038,N,01131.000,E,1,08,0.9,545.4,M,46.9,M,,")
        + nmea("HCHDM,400.0,M")
        + b"$HCHDT,12.0,T\r\n"  # no checksum: rejected by default
        + nmea("HCHDM,10.0,M")
    )
    async with running(driver):
        for i in range(0, len(stream), 7):  # split across reads
            link.feed(stream[i : i + 7])
        await advance(clock, 0.1)
        got = headings(sub)
        assert [(h.heading_deg, h.source) for h in got] == [
            (45.0, "nmea.HDT"),
            (pytest.approx(96.8), "nmea.HDG"),
            (10.0, "nmea.HDM"),
        ]
        health = driver.health()
        assert health.bad_checksums == 1
        assert health.rejected == 1  # the 400° one
        assert driver.ignored >= 2  # GGA, missing checksum


async def test_nmea_compass_silent_then_unplugged_reconnects() -> None:
    ctx = context("nmea")
    clock = ctx.clock
    assert isinstance(clock, VirtualClock)
    first, second = FakeByteLink(), FakeByteLink()
    cfg = NmeaCompassConfig(timeout_s=0.5, max_missed=2)
    driver = NmeaCompass(cfg, ctx, opener=FakeOpener([first, second]), rng=random.Random(3))
    async with running(driver):
        first.feed(nmea("HCHDT,1.0,T"))
        await advance(clock, 1.2)
        assert driver.health().state is SensorState.LOST
        await advance(clock, 1.0)
        second.feed(nmea("HCHDT,2.0,T"))
        await advance(clock, 0.05)
        assert driver.health().state is SensorState.OK
        second.fail()
        await advance(clock, 0.05)
        assert driver.health().state is SensorState.LOST
    assert first.closed and second.closed


@settings(max_examples=150, deadline=None)
@given(
    noise=st.lists(st.binary(max_size=120), min_size=1, max_size=8),
    values=st.lists(st.integers(0, 3599), min_size=1, max_size=8),
    cut=st.integers(1, 40),
)
def test_line_splitter_recovers_every_sentence_from_noise(
    noise: list[bytes], values: list[int], cut: int
) -> None:
    # noise never contains '$' or newlines: then every embedded sentence must come out intact
    clean = [n.replace(b"$", b"").replace(b"\n", b"") for n in noise]
    sentences = [nmea(f"HCHDT,{v / 10:.1f},T") for v in values]
    stream = b"".join(b"\n" + clean[i % len(clean)] + b"\n" + s for i, s in enumerate(sentences))
    splitter = NmeaLineSplitter()
    lines: list[str] = []
    for i in range(0, len(stream), cut):
        lines += splitter.feed(stream[i : i + cut])
    expected = [s.decode().strip() for s in sentences]
    assert [ln for ln in lines if ln in expected] == expected


async def test_mavlink_compass_feed_is_not_crowded_by_other_telemetry() -> None:
    # A burst of other messages right after an ATTITUDE (a reconnect flushes a backlog) must
    # not push it out of the driver's 16-slot feed: the feed only takes the names it reads.
    ctx, clock, driver, sub = _mavlink_compass()
    async with running(driver):
        await advance(clock, 0.05)
        ctx.bus.publish(
            Topics.TELEMETRY,
            MavlinkTelemetry(clock.now(), "ATTITUDE", {"roll": 0.0, "pitch": 0.0, "yaw": 0.5}),
        )
        for k in range(40):
            ctx.bus.publish(
                Topics.TELEMETRY, MavlinkTelemetry(clock.now(), "VFR_HUD", {"heading": k})
            )
        await advance(clock, 0.05)
        got = headings(sub)
        feed_stats = [
            s for s in ctx.bus.stats(Topics.TELEMETRY).subscribers if s.name.startswith("sensors.")
        ]
    assert [round(h.heading_deg, 3) for h in got] == [round(math.degrees(0.5), 3)]
    assert [(s.delivered, s.dropped) for s in feed_stats] == [(1, 0)]
