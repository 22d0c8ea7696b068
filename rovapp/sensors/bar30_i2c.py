"""Bar30 (MS5837-30BA) read directly over I2C: PROM with CRC, D1/D2 conversions, compensation.

Only for set-ups where the companion owns the sensor's bus: on a standard BlueROV2 the Bar30
hangs off the autopilot's I2C and its depth comes over MAVLink (``depth_mavlink``); opening the
same bus from here as well would corrupt both readers' transfers.
"""

from __future__ import annotations

import random
import struct
from typing import ClassVar

from pydantic import Field, field_validator

from rovapp.messages import DepthReading, Topics
from rovapp.plugins import PluginContext
from rovapp.sensors.base import DeviceLostError, SupervisedConfig, SupervisedDriver
from rovapp.sensors.depth import DepthConfig, check_depth_reading, depth_from_pressure
from rovapp.sensors.i2c import I2CDevice, I2COpener, i2c_opener_from
from rovapp.sensors.ms5837 import Calibration, compensate
from rovapp.sensors.surface import SurfaceCalibration
from rovapp.sensors.uri import check_connect_uri

__all__ = ["Bar30Config", "Bar30Driver"]

_RESET, _ADC_READ, _PROM, _CONVERT_D1, _CONVERT_D2 = 0x1E, 0x00, 0xA0, 0x40, 0x50
#: Oversampling ratios by index; rev C2 parts (30BA26) only go to 4096.
_OSR = (256, 512, 1024, 2048, 4096, 8192)


class Bar30Config(SupervisedConfig):
    """``[sensors.<name>]`` of ``plugin = "bar30_i2c"``."""

    connect: str = Field("i2c:1:0x76", description="i2c:BUS:ADDRESS (the MS5837 is at 0x76)")
    interval_s: float = Field(0.1, ge=0.025, le=60.0, description="reading period, s")
    oversampling: int = Field(4096, description="256, 512, 1024, 2048, 4096 (8192: old parts)")
    depth: DepthConfig = Field(default_factory=DepthConfig, description="fluid and limits")

    @field_validator("connect")
    @classmethod
    def _connect(cls, value: str) -> str:
        return check_connect_uri(value, ("i2c",))

    @field_validator("oversampling")
    @classmethod
    def _osr(cls, value: int) -> int:
        if value not in _OSR:
            msg = f"oversampling must be one of {_OSR}"
            raise ValueError(msg)
        return value


class Bar30Driver(SupervisedDriver[I2CDevice]):
    """The Bar30 I2C sensor plugin: depth, pressure, temperature on ``Topics.DEPTH``.

    Args:
        config: validated config.
        ctx: plugin context; ``ctx.services["sensors.i2c_opener"]`` may inject an I2C opener.
        opener: I2C opener overriding the context's (tests: a ``FakeMS5837``).
        rng: backoff jitter source.
    """

    Config: ClassVar[type[Bar30Config]] = Bar30Config

    def __init__(
        self,
        config: Bar30Config,
        ctx: PluginContext,
        *,
        opener: I2COpener | None = None,
        rng: random.Random | None = None,
    ) -> None:
        super().__init__(ctx, config, rng=rng)
        self.config = config
        self._opener = opener if opener is not None else i2c_opener_from(ctx.services)
        self.surface = SurfaceCalibration(config.depth)
        index = _OSR.index(config.oversampling)
        self._d1_cmd = _CONVERT_D1 + 2 * index
        self._d2_cmd = _CONVERT_D2 + 2 * index
        # datasheet max conversion time ≈ 2.28 µs·OSR; wait a little longer, as BR's library does
        self._conversion_s = 2.5e-6 * config.oversampling
        self.calibration: Calibration | None = None

    async def calibrate_surface(self) -> float:
        """Re-measure the surface pressure from the next readings (vehicle at the surface).

        Returns:
            The new surface pressure, Pa (put it in ``depth.surface_pressure_pa``).
        """
        return await self.surface.start()

    async def _open(self) -> I2CDevice:
        return await self._opener(self.config.connect)

    async def _close(self, resource: I2CDevice) -> None:
        await resource.aclose()

    async def _read_prom(self, dev: I2CDevice) -> Calibration:
        await dev.write_byte(_RESET)
        await self._clock.sleep(0.01)  # reset reloads the PROM: 2.8 ms max, be generous
        words = []
        for i in range(7):
            raw = await dev.read_block(_PROM + 2 * i, 2)
            words.append(struct.unpack(">H", raw)[0])
        try:
            return Calibration.from_prom(words)
        except ValueError as exc:
            self._health.reject(str(exc))
            raise DeviceLostError(str(exc)) from None

    async def _convert(self, dev: I2CDevice, command: int) -> int:
        await dev.write_byte(command)
        await self._clock.sleep(self._conversion_s)
        raw = await dev.read_block(_ADC_READ, 3)
        return int.from_bytes(raw[:3], "big")

    async def _session(self, resource: I2CDevice) -> None:
        self.calibration = cal = await self._read_prom(resource)
        clock = self._clock
        next_t = clock.now()
        while True:
            await clock.sleep_until(next_t)
            next_t = max(next_t + self.config.interval_s, clock.now())
            d1 = await self._convert(resource, self._d1_cmd)
            d2 = await self._convert(resource, self._d2_cmd)
            stamp = clock.now()
            if d1 == 0 or d2 == 0:
                # the ADC reads 0 when read before the conversion ended (or twice)
                self._reject("ADC returned 0 (conversion not finished)")
                continue
            result = compensate(cal, d1, d2)
            self._handle(result.pressure_pa, result.temperature_c, stamp)
            self._health.maybe_publish()

    def _handle(self, pressure_pa: float, temperature_c: float, stamp: float) -> None:
        self.surface.offer(pressure_pa)
        depth_m = depth_from_pressure(pressure_pa, self.config.depth, self.surface.pressure_pa)
        why = check_depth_reading(pressure_pa, temperature_c, depth_m, self.config.depth)
        if why is not None:
            self._reject(why)
            return
        reading = DepthReading(stamp, depth_m, pressure_pa, temperature_c, source="bar30.i2c")
        self._publish(Topics.DEPTH, reading, stamp)
