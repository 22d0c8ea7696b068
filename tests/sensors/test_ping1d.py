from __future__ import annotations

import random
import struct

import pytest
from brping import definitions as d

from rovapp.clock import VirtualClock
from rovapp.messages import SensorState, Topics
from rovapp.sensors.fakes import ChunkResponder, DeviceCoreLink, FakeByteLink, FakeOpener
from rovapp.sensors.links import LinkClosedError
from rovapp.sensors.ping1d import Ping1DConfig, Ping1DDriver
from rovapp.sim.ping_devices import PING1D_DEFINITIONS, Ping1DDevice, encode_message
from tests.sensors.helpers import Ping1DSource, advance, context, running


def distance_frame(mm: int, confidence: int) -> bytes:
    return encode_message(
        PING1D_DEFINITIONS,
        d.PING1D_DISTANCE,
        {
            "distance": mm,
            "confidence": confidence,
            "transmit_duration": 100,
            "ping_number": 1,
            "scan_start": 0,
            "scan_length": 5000,
            "gain_setting": 0,
        },
        src=1,
    )


def ack(msg_id: int) -> bytes:
    return encode_message(PING1D_DEFINITIONS, d.COMMON_ACK, {"acked_id": msg_id}, src=1)


ACKS = [ack(d.PING1D_SET_SPEED_OF_SOUND), ack(d.PING1D_SET_PING_INTERVAL), ack(1003)]


def make(opener: FakeOpener, **cfg: object) -> tuple[Ping1DDriver, VirtualClock]:
    ctx = context("echo")
    driver = Ping1DDriver(
        Ping1DConfig.model_validate(cfg), ctx, opener=opener, rng=random.Random(0)
    )
    assert isinstance(ctx.clock, VirtualClock)
    return driver, ctx.clock


async def test_readings_from_simulated_device_core() -> None:
    source = Ping1DSource(2.345, 87)
    ctx = context("echo")
    clock = ctx.clock
    assert isinstance(clock, VirtualClock)
    core = Ping1DDevice(source)
    link = DeviceCoreLink(core, clock)
    driver = Ping1DDriver(Ping1DConfig(), ctx, opener=FakeOpener([link]))
    sub = ctx.bus.queue(Topics.PING1D, "t", maxsize=100)
    async with running(driver) as ready:
        await advance(clock, 1.0)
        assert ready.is_set()
        health = driver.health()
        assert health.state is SensorState.OK
        assert health.rate_hz == pytest.approx(10.0, rel=0.1)
    readings = [sub.poll() for _ in range(sub.pending)]
    assert 9 <= len(readings) <= 11  # 10 Hz for one second
    assert all(r is not None and r.distance_m == pytest.approx(2.345) for r in readings)
    assert readings[0] is not None and readings[0].confidence == pytest.approx(0.87)
    assert core.speed_of_sound == 1_500_000 and core.ping_interval == 100
    assert driver.health().state is SensorState.STOPPED


async def test_fixed_range_and_speed_of_sound_are_sent() -> None:
    ctx = context("echo")
    assert isinstance(ctx.clock, VirtualClock)
    core = Ping1DDevice(Ping1DSource(3.0))
    link = DeviceCoreLink(core, ctx.clock)
    cfg = Ping1DConfig(auto_range=False, scan_start_m=0.5, scan_length_m=6, speed_of_sound_m_s=1480)
    driver = Ping1DDriver(cfg, ctx, opener=FakeOpener([link]))
    async with running(driver) as ready:
        await advance(ctx.clock, 0.3)
        assert ready.is_set()
    assert (core.scan_start, core.scan_length, core.mode_auto) == (500, 6000, 0)
    assert core.speed_of_sound == 1_480_000


async def test_out_of_range_and_bad_confidence_rejected_never_published() -> None:
    script = [*ACKS, distance_frame(60_000, 90), distance_frame(1500, 0), distance_frame(1500, 250)]
    script.append(distance_frame(1500, 80))
    link = FakeByteLink(ChunkResponder(script))
    driver, clock = make(FakeOpener([link]))
    sub = driver._bus.queue(Topics.PING1D, "t")
    async with running(driver):
        await advance(clock, 0.45)
    published = [sub.poll() for _ in range(sub.pending)]
    assert [r.distance_m for r in published if r] == [1.5]
    assert driver.health().rejected == 3


async def test_truncated_frames_and_bad_checksums_are_counted_and_survived() -> None:
    good = distance_frame(1200, 70)
    corrupt = bytearray(good)
    corrupt[-1] ^= 0xFF
    short_payload = encode_message(PING1D_DEFINITIONS, d.COMMON_ACK, {"acked_id": 1})[:-2]
    truncated = good[:10]
    # a frame claiming message 1212 with a 4-byte payload: framed fine, too short to decode
    head = struct.pack("<2sHHBB", b"BR", 4, d.PING1D_DISTANCE, 1, 0) + b"\x01\x02\x03\x04"
    too_short = head + struct.pack("<H", sum(head) & 0xFFFF)
    script: list[bytes | list[bytes] | None] = [
        *ACKS,
        bytes(corrupt),
        [truncated],
        too_short,
        short_payload,
        good,
    ]
    link = FakeByteLink(ChunkResponder(script))
    driver, clock = make(FakeOpener([link]), reply_timeout_s=0.05)
    sub = driver._bus.queue(Topics.PING1D, "t")
    async with running(driver):
        await advance(clock, 0.6)
    health = driver.health()
    assert health.bad_checksums == 1
    assert health.timeouts >= 4  # corrupt, truncated, too short, unterminated: no reply each
    published = [sub.poll() for _ in range(sub.pending)]
    assert [r.distance_m for r in published if r] == [1.2]


async def test_silent_device_is_lost_then_reconnected_with_backoff() -> None:
    source = Ping1DSource(1.0)
    ctx = context("echo")
    clock = ctx.clock
    assert isinstance(clock, VirtualClock)
    links = [DeviceCoreLink(Ping1DDevice(source), clock) for _ in range(2)]
    opener = FakeOpener([links[0], LinkClosedError("gone"), LinkClosedError("gone"), links[1]])
    cfg = Ping1DConfig(max_missed=3, reply_timeout_s=0.2)
    driver = Ping1DDriver(cfg, ctx, opener=opener, rng=random.Random(1))
    health_q = ctx.bus.queue(Topics.HEALTH, "t", maxsize=500)
    sub = ctx.bus.latest(Topics.PING1D, "t")
    async with running(driver):
        await advance(clock, 0.5)
        assert sub.poll() is not None
        links[0].mute = True
        await advance(clock, 1.0)
        assert driver.health().state is SensorState.LOST
        await advance(clock, 10.0, step=0.05)
        states = [h.state for h in (health_q.poll() for _ in range(health_q.pending)) if h]
        assert SensorState.LOST in states
        assert driver.health().state is SensorState.OK
        assert sub.poll() is not None
    assert len(opener.opened) == 4
    assert driver.health().reconnects == 3
    assert links[0].closed


async def test_link_failure_mid_session_reconnects() -> None:
    source = Ping1DSource(1.0)
    ctx = context("echo")
    clock = ctx.clock
    assert isinstance(clock, VirtualClock)
    first = DeviceCoreLink(Ping1DDevice(source), clock)
    opener = FakeOpener([first], factory=lambda: DeviceCoreLink(Ping1DDevice(source), clock))
    driver = Ping1DDriver(Ping1DConfig(), ctx, opener=opener, rng=random.Random(2))
    async with running(driver):
        await advance(clock, 0.3)
        first.fail("cable pulled")
        await advance(clock, 3.0, step=0.05)
        assert driver.health().reconnects == 1
        assert driver.health().state is SensorState.OK
    assert first.closed


def test_config_rejects_bad_values() -> None:
    with pytest.raises(ValueError, match="connect"):
        Ping1DConfig(connect="i2c:1:0x76")
    with pytest.raises(ValueError, match="extra"):
        Ping1DConfig.model_validate({"intervall_s": 1})
    with pytest.raises(ValueError, match="min_distance_m"):
        Ping1DConfig(min_distance_m=5, max_distance_m=4)


async def test_setters_without_ack_do_not_stop_the_readings() -> None:
    # a firmware that never acks setters but answers distance requests
    def respond(sent: bytes) -> list[bytes]:
        msg_id = int.from_bytes(sent[4:6], "little")
        return [distance_frame(4321, 55)] if msg_id == d.COMMON_GENERAL_REQUEST else []

    driver, clock = make(FakeOpener([FakeByteLink(respond)]), reply_timeout_s=0.1)
    sub = driver._bus.latest(Topics.PING1D, "t")
    async with running(driver) as ready:
        await advance(clock, 0.6)
        assert ready.is_set()
        reading = sub.poll()
        assert reading is not None and reading.distance_m == 4.321
        assert driver.health().timeouts == 3  # the three unacked setters
        assert driver.health().reconnects == 0


class BrokenLink(FakeByteLink):
    """A transport whose read fails in a way no driver expects."""

    async def receive(self) -> bytes:
        raise RuntimeError("driver bug below the parser")


async def test_unexpected_reader_failure_ends_the_session_visibly() -> None:
    source = Ping1DSource(1.0)
    ctx = context("echo")
    clock = ctx.clock
    assert isinstance(clock, VirtualClock)
    good = DeviceCoreLink(Ping1DDevice(source), clock)
    driver = Ping1DDriver(Ping1DConfig(), ctx, opener=FakeOpener([BrokenLink(), good]))
    async with running(driver):
        await advance(clock, 0.05)
        assert driver.health().state is SensorState.LOST
        assert "reader failed: RuntimeError" in driver.health().detail
        await advance(clock, 1.5)
        assert driver.health().state is SensorState.OK


async def test_a_device_that_answers_nonsense_is_ready_but_publishes_nothing() -> None:
    # Out of water on the bench: confidence 0 on every reply. The device talks, so the driver is
    # ready (the service comes up); nothing is published, so the START checks see a sensor
    # without valid readings and refuse.
    script = [*ACKS, *(distance_frame(1500, 0) for _ in range(4))]
    link = FakeByteLink(ChunkResponder(script))
    driver, clock = make(FakeOpener([link]))
    sub = driver._bus.queue(Topics.PING1D, "t")
    async with running(driver) as ready:
        await advance(clock, 0.45)
        assert ready.is_set()
    assert sub.pending == 0 and driver.health().rejected >= 1
