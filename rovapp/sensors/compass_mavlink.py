"""Compass from the autopilot: heading from ``ATTITUDE.yaw`` or ``VFR_HUD.heading`` via the bus."""

from __future__ import annotations

import math
import random
from typing import ClassVar, Literal

from pydantic import Field

from rovapp.messages import HeadingReading, MavlinkTelemetry, Topics
from rovapp.plugins import PluginContext
from rovapp.sensors.telemetry_driver import TelemetryDriver, TelemetryDriverConfig

__all__ = ["MavlinkCompass", "MavlinkCompassConfig"]


class MavlinkCompassConfig(TelemetryDriverConfig):
    """``[sensors.<name>]`` of ``plugin = "compass_mavlink"``."""

    message: Literal["ATTITUDE", "VFR_HUD"] = Field(
        "ATTITUDE", description="ATTITUDE.yaw (rad, EKF) or VFR_HUD.heading (integer degrees)"
    )
    offset_deg: float = Field(
        0.0, ge=-180.0, le=180.0, description="added to the heading (mount or declination), °"
    )


class MavlinkCompass(TelemetryDriver):
    """Heading in degrees [0, 360) on ``Topics.HEADING``, source ``mavlink.<MESSAGE>``."""

    Config: ClassVar[type[MavlinkCompassConfig]] = MavlinkCompassConfig

    def __init__(
        self,
        config: MavlinkCompassConfig,
        ctx: PluginContext,
        *,
        rng: random.Random | None = None,
    ) -> None:
        super().__init__(config, ctx, rng=rng)
        self.config = config
        self.names = frozenset({config.message})

    def _handle(self, message: MavlinkTelemetry) -> None:
        if message.name == "ATTITUDE":
            yaw = self._field(message, "yaw")
            if yaw is None or not -math.pi - 1e-6 <= yaw <= math.pi + 1e-6:
                self._reject(f"ATTITUDE.yaw {yaw!r} outside ±π")
                return
            heading = math.degrees(yaw)
        else:
            value = self._field(message, "heading")
            if value is None or not 0.0 <= value <= 360.0:
                self._reject(f"VFR_HUD.heading {value!r} outside 0..360")
                return
            heading = value
        heading = (heading + self.config.offset_deg) % 360.0
        reading = HeadingReading(message.stamp, heading, source=f"mavlink.{message.name}")
        self._publish(Topics.HEADING, reading, message.stamp)
