"""Depth from the autopilot's external pressure sensor (``SCALED_PRESSURE2``) via the bus."""

from __future__ import annotations

import random
from typing import ClassVar, Literal

from pydantic import Field

from rovapp.messages import DepthReading, MavlinkTelemetry, Topics
from rovapp.plugins import PluginContext
from rovapp.sensors.depth import DepthConfig, check_depth_reading, depth_from_pressure
from rovapp.sensors.surface import SurfaceCalibration
from rovapp.sensors.telemetry_driver import TelemetryDriver, TelemetryDriverConfig

__all__ = ["MavlinkDepth", "MavlinkDepthConfig"]


class MavlinkDepthConfig(TelemetryDriverConfig):
    """``[sensors.<name>]`` of ``plugin = "depth_mavlink"``."""

    message: Literal["SCALED_PRESSURE", "SCALED_PRESSURE2", "SCALED_PRESSURE3"] = Field(
        "SCALED_PRESSURE2",
        description="the Bar30 is the 2nd baro on Pixhawk/Navigator, the 3rd on a Cube",
    )
    depth: DepthConfig = Field(default_factory=DepthConfig, description="fluid and limits")


class MavlinkDepth(TelemetryDriver):
    """Depth, pressure and temperature on ``Topics.DEPTH``, source ``mavlink.<MESSAGE>``."""

    Config: ClassVar[type[MavlinkDepthConfig]] = MavlinkDepthConfig

    def __init__(
        self,
        config: MavlinkDepthConfig,
        ctx: PluginContext,
        *,
        rng: random.Random | None = None,
    ) -> None:
        super().__init__(config, ctx, rng=rng)
        self.config = config
        self.names = frozenset({config.message})
        self.surface = SurfaceCalibration(config.depth)

    async def calibrate_surface(self) -> float:
        """Re-measure the surface pressure from the next readings (vehicle at the surface).

        Returns:
            The new surface pressure, Pa (put it in ``depth.surface_pressure_pa``).
        """
        return await self.surface.start()

    def _handle(self, message: MavlinkTelemetry) -> None:
        press = self._field(message, "press_abs")  # hPa
        temp = self._field(message, "temperature")  # cdegC
        if press is None or temp is None:
            self._reject(f"{message.name} lacks press_abs/temperature")
            return
        pressure_pa, temperature_c = press * 100.0, temp / 100.0
        self.surface.offer(pressure_pa)
        depth_m = depth_from_pressure(pressure_pa, self.config.depth, self.surface.pressure_pa)
        why = check_depth_reading(pressure_pa, temperature_c, depth_m, self.config.depth)
        if why is not None:
            self._reject(why)
            return
        reading = DepthReading(
            message.stamp, depth_m, pressure_pa, temperature_c, source=f"mavlink.{message.name}"
        )
        self._publish(Topics.DEPTH, reading, message.stamp)
