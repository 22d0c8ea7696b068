from __future__ import annotations

import asyncio
import random

import pytest

from rovapp.clock import VirtualClock
from rovapp.messages import DepthReading, MavlinkTelemetry, SensorState, Topics
from rovapp.sensors.bar30_i2c import Bar30Config, Bar30Driver
from rovapp.sensors.depth import G
from rovapp.sensors.depth_mavlink import MavlinkDepth, MavlinkDepthConfig
from rovapp.sensors.fakes import DATASHEET_D1, DATASHEET_D2, DATASHEET_PROM, FakeMS5837
from rovapp.sensors.i2c import I2CDevice
from rovapp.sensors.ms5837 import Calibration, compensate, crc4, first_order
from tests.sensors.helpers import advance, context, running


def test_datasheet_worked_example_first_order() -> None:
    cal = Calibration.from_prom(DATASHEET_PROM)
    result = first_order(cal, DATASHEET_D1, DATASHEET_D2)
    assert result.temp_cdeg == 1981  # 19.81 °C
    assert result.pressure_dmbar == 39998  # 3999.8 mbar


def test_second_order_below_20c_matches_hand_computation() -> None:
    cal = Calibration.from_prom(DATASHEET_PROM)
    # datasheet example is at 19.81 °C: Ti = 3·dT²/2^33 = 0, OFFi = 3·19²/2 = 541,
    # SENSi = 5·19²/8 = 225 -> P2 = ((D1·(SENS−225))>>21 − (OFF−541))>>13
    dt = -5962
    off, sens = 36352 * 2**16 + ((22354 * dt) >> 7), 34982 * 2**15 + ((20328 * dt) >> 8)
    p2 = (((DATASHEET_D1 * (sens - 225)) >> 21) - (off - 541)) >> 13
    assert compensate(cal, DATASHEET_D1, DATASHEET_D2).pressure_dmbar == p2


def reference_30ba(d1: int, d2: int) -> tuple[int, int]:
    """The datasheet's flow chart written out step by step (30BA, integer, shifts)."""
    c1, c2, c3, c4, c5, c6 = 34982, 36352, 20328, 22354, 26646, 26146
    dt = d2 - c5 * 256
    temp = 2000 + ((dt * c6) >> 23)
    off = c2 * 65536 + ((c4 * dt) >> 7)
    sens = c1 * 32768 + ((c3 * dt) >> 8)
    if temp >= 2000:
        ti, offi, sensi = (2 * dt * dt) >> 37, ((temp - 2000) ** 2) >> 4, 0
    else:
        ti, offi, sensi = (
            (3 * dt * dt) >> 33,
            (3 * (temp - 2000) ** 2) >> 1,
            (5 * (temp - 2000) ** 2) >> 3,
        )
        if temp < -1500:
            offi += 7 * (temp + 1500) ** 2
            sensi += 4 * (temp + 1500) ** 2
    return temp - ti, (((d1 * (sens - sensi)) >> 21) - (off - offi)) >> 13


@pytest.mark.parametrize("d2_shift", [-1_200_000, -400_000, 0, 300_000, 900_000])
def test_second_order_branches_match_the_datasheet_flow(d2_shift: int) -> None:
    cal = Calibration.from_prom(DATASHEET_PROM)
    d2 = DATASHEET_D2 + d2_shift
    got = compensate(cal, DATASHEET_D1, d2)
    assert (got.temp_cdeg, got.pressure_dmbar) == reference_30ba(DATASHEET_D1, d2)
    first = first_order(cal, DATASHEET_D1, d2).temp_cdeg
    assert got.temp_cdeg <= first  # Ti is never negative
    if d2_shift == -1_200_000:
        assert first < -1500  # the very-cold branch is exercised


def test_prom_crc_detects_corruption() -> None:
    words = list(DATASHEET_PROM)
    assert crc4(words) == words[0] >> 12
    words[3] ^= 0x0100
    with pytest.raises(ValueError, match="CRC"):
        Calibration.from_prom(words)
    assert Calibration.from_prom(DATASHEET_PROM).version == 0x1A


def opener_for(*devices: FakeMS5837 | OSError):  # type: ignore[no-untyped-def]
    queue = list(devices)

    async def open_(uri: str) -> I2CDevice:
        item = queue.pop(0) if queue else OSError(2, "no such bus")
        if isinstance(item, OSError):
            raise item
        return item

    return open_


async def test_bar30_reads_datasheet_values_over_fake_i2c() -> None:
    ctx = context("bar30")
    clock = ctx.clock
    assert isinstance(clock, VirtualClock)
    fake = FakeMS5837()
    cfg = Bar30Config.model_validate({"depth": {"surface_pressure_pa": 101_300.0}})
    driver = Bar30Driver(cfg, ctx, opener=opener_for(fake))
    sub = ctx.bus.queue(Topics.DEPTH, "t", maxsize=100)
    async with running(driver) as ready:
        await advance(clock, 1.0, step=0.005)
        assert ready.is_set()
        assert driver.health().state is SensorState.OK
    readings: list[DepthReading] = list(iter(sub.poll, None))
    assert 8 <= len(readings) <= 11  # 10 Hz
    r = readings[0]
    assert r.temperature_c == pytest.approx(19.81)
    assert r.pressure_pa == pytest.approx(399_980.0)
    assert r.depth_m == pytest.approx((399_980.0 - 101_300.0) / (1028.0 * G))
    assert fake.commands[0] == 0x1E and 0x48 in fake.commands and 0x58 in fake.commands


async def test_bar30_bad_crc_and_unplug_then_reconnect() -> None:
    ctx = context("bar30")
    clock = ctx.clock
    assert isinstance(clock, VirtualClock)
    corrupt = FakeMS5837(prom=[DATASHEET_PROM[0], 1, 2, 3, 4, 5, 6])
    good = FakeMS5837()
    driver = Bar30Driver(
        Bar30Config(),
        ctx,
        opener=opener_for(corrupt, OSError(121, "x"), good),
        rng=random.Random(0),
    )
    async with running(driver):
        await advance(clock, 3.0, step=0.01)
        assert driver.health().state is SensorState.OK
        assert driver.health().reconnects == 2
        assert driver.health().rejected >= 1  # the CRC failure
        good.unplugged = True
        await advance(clock, 0.3)
        assert driver.health().state is SensorState.LOST


async def test_bar30_out_of_range_rejected() -> None:
    ctx = context("bar30")
    clock = ctx.clock
    assert isinstance(clock, VirtualClock)
    fake = FakeMS5837(d1=16_000_000)  # far beyond 30 bar
    driver = Bar30Driver(Bar30Config(), ctx, opener=opener_for(fake))
    sub = ctx.bus.latest(Topics.DEPTH, "t")
    async with running(driver):
        await advance(clock, 0.5)
    assert sub.poll() is None
    assert driver.health().rejected >= 3


async def test_bar30_surface_calibration_command() -> None:
    ctx = context("bar30")
    clock = ctx.clock
    assert isinstance(clock, VirtualClock)
    cfg = Bar30Config.model_validate({"depth": {"calibration_samples": 3}})
    fake = FakeMS5837(d1=4_510_345)  # 1012.9 mbar at the datasheet's PROM
    driver = Bar30Driver(cfg, ctx, opener=opener_for(fake))
    sub = ctx.bus.latest(Topics.DEPTH, "t")
    async with running(driver):
        await advance(clock, 0.2)
        before = sub.poll()
        assert before is not None and before.depth_m == pytest.approx(
            (101_290 - 101_325) / (1028 * G)
        )
        result = asyncio.ensure_future(driver.calibrate_surface())
        await advance(clock, 0.5)
        assert result.done()
        assert result.result() == pytest.approx(101_290.0)
        await advance(clock, 0.2)
        reading = sub.poll()
    assert reading is not None and reading.depth_m == pytest.approx(0.0)


def pressure_msg(stamp: float, hpa: float, cdeg: float = 1500.0) -> MavlinkTelemetry:
    fields = {"time_boot_ms": 0.0, "press_abs": hpa, "press_diff": 0.0, "temperature": cdeg}
    return MavlinkTelemetry(stamp, "SCALED_PRESSURE2", fields)


async def test_mavlink_depth_from_scaled_pressure2() -> None:
    ctx = context("depth")
    clock = ctx.clock
    assert isinstance(clock, VirtualClock)
    cfg = MavlinkDepthConfig.model_validate({"depth": {"fluid_density_kg_m3": 1000.0}})
    driver = MavlinkDepth(cfg, ctx)
    sub = ctx.bus.queue(Topics.DEPTH, "t")
    async with running(driver):
        await advance(clock, 0.01)
        ctx.bus.publish(Topics.TELEMETRY, pressure_msg(clock.now(), 1213.25))
        ctx.bus.publish(Topics.TELEMETRY, pressure_msg(clock.now(), 40_000.0))  # 40 bar: no
        ctx.bus.publish(Topics.TELEMETRY, pressure_msg(clock.now(), 1100.0, 9000.0))  # 90 °C: no
        ctx.bus.publish(
            Topics.TELEMETRY, MavlinkTelemetry(clock.now(), "SCALED_PRESSURE", {"press_abs": 1.0})
        )
        await advance(clock, 0.01)
    got = list(iter(sub.poll, None))
    assert len(got) == 1
    assert got[0].depth_m == pytest.approx((121_325.0 - 101_325.0) / (1000.0 * G))
    assert got[0].temperature_c == 15.0 and got[0].source == "mavlink.SCALED_PRESSURE2"
    assert driver.health().rejected == 2


async def test_mavlink_depth_calibrates_on_start() -> None:
    ctx = context("depth")
    clock = ctx.clock
    assert isinstance(clock, VirtualClock)
    cfg = MavlinkDepthConfig.model_validate(
        {"depth": {"calibrate_on_start": True, "calibration_samples": 2}}
    )
    driver = MavlinkDepth(cfg, ctx)
    sub = ctx.bus.latest(Topics.DEPTH, "t")
    async with running(driver):
        await advance(clock, 0.01)
        for hpa in (1010.0, 1012.0, 1011.0):
            ctx.bus.publish(Topics.TELEMETRY, pressure_msg(clock.now(), hpa))
            await advance(clock, 0.05)
    assert driver.surface.pressure_pa == pytest.approx(101_100.0)
    last = sub.poll()
    assert last is not None and last.depth_m == pytest.approx(0.0)
