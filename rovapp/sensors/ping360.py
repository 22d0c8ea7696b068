"""Ping360 scanning-sonar driver: a sector of fixed angles per cycle, one wall range per angle.

Each cycle commands every configured sector angle in turn (``transducer`` with ``transmit=1``),
waits for that angle's ``device_data``, runs the wall detector on the echo profile and, after
the last angle, publishes one :class:`~rovapp.messages.SonarScan` on ``Topics.SONAR`` (stamped
with the time of its last echo). A missing or rejected angle is ``nan`` with confidence 0.

Angles: the paper's sector angle α (180° perpendicular to the followed wall, smaller towards the
bow, 90° the bow) becomes a bearing from the bow, clockwise positive: ``90 − α`` for a wall on
the port side, ``α − 90`` on starboard. The head angle is that bearing less ``mount_offset_deg``
(the bearing of head angle 0), mirrored when the head counts anticlockwise, in gradians
(0.9° each) rounded to the nearest one.
"""

from __future__ import annotations

import asyncio
import math
import random
from typing import Any, ClassVar, Literal

from brping import definitions as d
from pydantic import Field, field_validator

from rovapp.clock import next_tick
from rovapp.messages import SonarScan, Topics
from rovapp.ping_protocol import PING360_DEFINITIONS
from rovapp.plugins import PluginContext
from rovapp.sensors.base import DeviceLostError, SupervisedConfig, SupervisedDriver
from rovapp.sensors.filters import LowPass, LowPassConfig
from rovapp.sensors.links import ByteLink, LinkOpener, opener_from
from rovapp.sensors.ping_client import PingClient, PingNackError, PreparedCommand
from rovapp.sensors.sonar_detector import (
    DetectorConfig,
    detect_wall,
    sample_period_for_range,
    transmit_duration_us,
)
from rovapp.sensors.uri import check_connect_uri

__all__ = ["Ping360Config", "Ping360Driver", "head_gradians"]

#: Gradians per turn of the head.
GRADIANS = 400


class Ping360Config(SupervisedConfig):
    """``[sensors.<name>]`` of a Ping360 (``plugin = "ping360"``)."""

    connect: str = Field(
        "udp:127.0.0.1:9092",
        description="udp:HOST:PORT (BlueOS bridge, rovapp sim) or serial:DEVICE:BAUD",
    )
    angles_deg: tuple[float, ...] = Field(
        (180.0, 172.0, 164.0, 156.0, 148.0),
        min_length=1,
        max_length=40,
        description="paper's sector angles: 180° perpendicular to the wall, 90° the bow",
    )
    sector_side: Literal["port", "starboard"] = Field(
        "port", description="side of the followed wall (clockwise circuit: port)"
    )
    mount_offset_deg: float = Field(
        0.0, ge=-180.0, le=180.0, description="bearing from the bow of head angle 0, clockwise"
    )
    head_clockwise: bool = Field(
        True, description="head angle grows clockwise seen from above (upright mount)"
    )
    range_m: float = Field(5.0, ge=0.5, le=50.0, description="listening range, m")
    number_of_samples: int = Field(1200, ge=200, le=1200, description="samples per profile")
    speed_of_sound_m_s: float = Field(
        1500.0, ge=1300.0, le=1800.0, description="turns sample times into ranges, m/s"
    )
    gain_setting: Literal[0, 1, 2] = Field(0, description="0 low, 1 normal, 2 high")
    transmit_frequency_khz: int = Field(750, ge=500, le=1000, description="kHz (650..850 usual)")
    transmit_duration_us: int = Field(
        0, ge=0, le=1000, description="pulse length, µs; 0: the firmware engineer's formula"
    )
    cycle_period_s: float = Field(
        0.2,
        ge=0.0,
        le=60.0,
        description="sector period: sectors start on its multiples (0: back to back)",
    )
    reply_timeout_s: float = Field(1.0, gt=0.0, le=10.0, description="wait per angle, s")
    max_missed: int = Field(
        3, ge=1, le=1000, description="consecutive sectors without any echo before 'lost'"
    )
    detector: DetectorConfig = Field(default_factory=DetectorConfig, description="detector")
    lowpass: LowPassConfig = Field(default_factory=LowPassConfig, description="range filter")

    @field_validator("connect")
    @classmethod
    def _connect(cls, value: str) -> str:
        return check_connect_uri(value, ("udp", "serial"))

    @field_validator("angles_deg")
    @classmethod
    def _angles(cls, value: tuple[float, ...]) -> tuple[float, ...]:
        if any(not 0.0 <= a <= 360.0 for a in value):
            msg = "sector angles must be in 0..360°"
            raise ValueError(msg)
        return value


def head_gradians(angle_deg: float, *, side: str, mount_offset_deg: float, clockwise: bool) -> int:
    """The head angle (gradians, 0..399) that looks along the paper's sector angle ``angle_deg``."""
    bearing = (90.0 - angle_deg) if side == "port" else (angle_deg - 90.0)
    head_deg = (bearing - mount_offset_deg) if clockwise else (mount_offset_deg - bearing)
    return round((head_deg % 360.0) / 0.9) % GRADIANS


class Ping360Driver(SupervisedDriver[ByteLink]):
    """The Ping360 sensor plugin.

    Args:
        config: validated config.
        ctx: plugin context; ``ctx.services["sensors.link_opener"]`` may inject a link opener.
        opener: link opener overriding the context's.
        rng: backoff jitter source.
    """

    Config: ClassVar[type[Ping360Config]] = Ping360Config

    def __init__(
        self,
        config: Ping360Config,
        ctx: PluginContext,
        *,
        opener: LinkOpener | None = None,
        rng: random.Random | None = None,
    ) -> None:
        super().__init__(ctx, config, rng=rng)
        self.config = config
        self._opener = opener if opener is not None else opener_from(ctx.services)
        c = config
        self.head_angles = tuple(
            head_gradians(
                a,
                side=c.sector_side,
                mount_offset_deg=c.mount_offset_deg,
                clockwise=c.head_clockwise,
            )
            for a in c.angles_deg
        )
        self.sample_period = sample_period_for_range(
            c.range_m, c.number_of_samples, c.speed_of_sound_m_s
        )
        self.transmit_duration = c.transmit_duration_us or transmit_duration_us(
            self.sample_period, c.range_m, c.speed_of_sound_m_s
        )
        self._filters = [LowPass(c.lowpass) for _ in c.angles_deg]

    async def _open(self) -> ByteLink:
        return await self._opener(self.config.connect)

    async def _close(self, resource: ByteLink) -> None:
        await resource.aclose()

    async def _session(self, resource: ByteLink) -> None:
        client = PingClient(resource, PING360_DEFINITIONS, self._clock, self._health)
        reader = asyncio.create_task(client.read_loop(), name=f"sensors.{self.name}.reader")
        try:
            await self._scan_loop(client)
        finally:
            reader.cancel()
            await asyncio.gather(reader, return_exceptions=True)

    def _transducer_fields(self, grad: int) -> dict[str, int]:
        c = self.config
        return {
            "mode": 1,
            "gain_setting": c.gain_setting,
            "angle": grad,
            "transmit_duration": self.transmit_duration,
            "sample_period": self.sample_period,
            "transmit_frequency": c.transmit_frequency_khz,
            "number_of_samples": c.number_of_samples,
            "transmit": 1,
            "reserved": 0,
        }

    async def _scan_loop(self, client: PingClient) -> None:
        clock = self._clock
        missed = 0
        # The sector's transducer commands never change: each is framed once per session (25
        # pings a second would otherwise re-pack and re-checksum the same bytes every time).
        commands = {
            grad: client.prepare(
                d.PING360_TRANSDUCER,
                self._transducer_fields(grad),
                reply_id=d.PING360_DEVICE_DATA,
            )
            for grad in self.head_angles
        }
        while True:
            start = clock.now()
            echoes = 0
            ranges: list[float] = []
            confidences: list[float] = []
            stamp = start
            for index, grad in enumerate(self.head_angles):
                result = await self._ping(client, grad, commands[grad])
                if result is None:
                    ranges.append(math.nan)
                    confidences.append(0.0)
                    continue
                echoes += 1
                stamp, range_m, confidence = result
                if self.config.lowpass.enabled:
                    range_m = self._filters[index].update(range_m, stamp)
                ranges.append(range_m)
                confidences.append(confidence if math.isfinite(range_m) else 0.0)
            if echoes == 0:
                missed += 1
                if missed >= self.config.max_missed:
                    msg = f"{missed} sectors without an echo"
                    raise DeviceLostError(msg)
            else:
                missed = 0
                if any(math.isfinite(r) for r in ranges):
                    scan = SonarScan(
                        stamp,
                        tuple(self.config.angles_deg),
                        tuple(ranges),
                        tuple(confidences),
                        source=self.name,
                    )
                    self._publish(Topics.SONAR, scan, stamp)
                else:
                    self._reject("no wall return at any angle")
            self._health.maybe_publish()
            # Sectors start on the shared tick grid (rovapp.clock.next_tick): the multiples of
            # cycle_period_s, so a slow sector skips a tick; only the first sector after a
            # (re)connect can be closer than cycle_period_s to the next.
            await clock.sleep_until(next_tick(clock.now(), self.config.cycle_period_s))

    async def _ping(
        self, client: PingClient, grad: int, command: PreparedCommand
    ) -> tuple[float, float, float] | None:
        """One transmit at ``grad``: (stamp, range, confidence), or ``None`` without a profile."""
        try:
            reply = await client.send_prepared(command, self.config.reply_timeout_s)
        except TimeoutError:
            client.resync()
            self._health.timeout(f"no echo profile at {grad} grad")
            return None
        except PingNackError as exc:
            self._reject(str(exc))
            return None
        stamp = self._clock.now()
        return self._evaluate(reply, grad, stamp)

    def _evaluate(
        self, reply: dict[str, Any], grad: int, stamp: float
    ) -> tuple[float, float, float] | None:
        c = self.config
        data = bytes(reply["data"])
        if int(reply["angle"]) != grad:
            self._reject(f"profile for {reply['angle']} grad, commanded {grad}")
            return None
        if len(data) != int(reply["data_length"]) or len(data) != int(reply["number_of_samples"]):
            self._reject(f"profile of {len(data)} samples, header says {reply['data_length']}")
            return None
        period = int(reply["sample_period"])  # the device's own, in case it clamped ours
        if not 80 <= period <= 40_000:
            self._reject(f"sample_period {period} outside 80..40000")
            return None
        found = detect_wall(data, period, c.speed_of_sound_m_s, c.detector)
        if math.isfinite(found.range_m) and not (
            c.detector.blanking_m <= found.range_m <= c.range_m * 1.05
        ):
            self._reject(f"range {found.range_m:.3f} m outside the listening window")
            return None
        return stamp, found.range_m, found.confidence
