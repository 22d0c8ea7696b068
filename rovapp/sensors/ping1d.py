"""Ping1D echosounder driver: distance and confidence from the Ping protocol's ``distance`` (1212).

Each session configures the device (speed of sound, ping interval, auto or fixed range), then
asks for ``distance`` once per ``interval_s`` on the clock and publishes what comes back, after
range and confidence checks, as :class:`~rovapp.messages.RangeReading` on ``Topics.PING1D`` —
or on the configured ``topic``, so a second, forward-looking Ping1D can feed another behaviour.
It uses 1212 rather than ``distance_simple`` (1211), whose brping 0.2.5 decoding is wrong.
"""

from __future__ import annotations

import asyncio
import random
from typing import Any, ClassVar

from brping import definitions as d
from pydantic import Field, field_validator, model_validator

from rovapp.bus import Topic
from rovapp.clock import next_tick
from rovapp.messages import RangeReading, Topics
from rovapp.ping_protocol import PING1D_DEFINITIONS
from rovapp.plugins import PluginContext
from rovapp.sensors.base import DeviceLostError, SupervisedConfig, SupervisedDriver
from rovapp.sensors.links import ByteLink, LinkOpener, opener_from
from rovapp.sensors.ping_client import PingClient, PingNackError
from rovapp.sensors.uri import check_connect_uri

__all__ = ["Ping1DConfig", "Ping1DDriver"]


class Ping1DConfig(SupervisedConfig):
    """``[sensors.<name>]`` of a Ping1D (``plugin = "ping1d"``)."""

    connect: str = Field(
        "udp:127.0.0.1:9090",
        description="udp:HOST:PORT (BlueOS bridge, rovapp sim) or serial:DEVICE:BAUD",
    )
    topic: str = Field(
        Topics.PING1D.name,
        pattern=r"^[a-z][a-z0-9_]*(\.[a-z][a-z0-9_]*)+$",
        description="bus topic of the readings; a second Ping1D (e.g. looking forward) "
        "publishes on its own topic, e.g. sensors.ping1d_forward",
    )
    interval_s: float = Field(0.1, ge=0.02, le=10.0, description="request period, s")
    speed_of_sound_m_s: float = Field(
        1500.0, ge=1300.0, le=1800.0, description="sent to the device (≈1480 fresh, 1520 salt)"
    )
    auto_range: bool = Field(True, description="let the device choose its scan window")
    scan_start_m: float = Field(0.0, ge=0.0, le=70.0, description="fixed window start, m")
    scan_length_m: float = Field(
        10.0, ge=1.0, le=70.0, description="fixed window length, m (device minimum 1 m)"
    )
    min_distance_m: float = Field(
        0.3, ge=0.0, le=100.0, description="shorter readings are rejected, m"
    )
    max_distance_m: float = Field(
        50.0, gt=0.0, le=100.0, description="longer readings are rejected, m"
    )
    min_confidence: float = Field(
        0.01, ge=0.0, le=1.0, description="readings with lower confidence are rejected (0..1)"
    )
    reply_timeout_s: float = Field(0.5, gt=0.0, le=10.0, description="wait per request, s")
    max_missed: int = Field(
        5, ge=1, le=1000, description="consecutive timeouts before the device counts as lost"
    )

    @field_validator("connect")
    @classmethod
    def _connect(cls, value: str) -> str:
        return check_connect_uri(value, ("udp", "serial"))

    @model_validator(mode="after")
    def _limits(self) -> Ping1DConfig:
        if self.min_distance_m >= self.max_distance_m:
            msg = "min_distance_m must be below max_distance_m"
            raise ValueError(msg)
        return self


class Ping1DDriver(SupervisedDriver[ByteLink]):
    """The Ping1D sensor plugin.

    Args:
        config: validated config.
        ctx: plugin context; ``ctx.services["sensors.link_opener"]`` may inject a link opener.
        opener: link opener overriding the context's (tests, ``rovapp probe``).
        rng: backoff jitter source.
    """

    Config: ClassVar[type[Ping1DConfig]] = Ping1DConfig

    def __init__(
        self,
        config: Ping1DConfig,
        ctx: PluginContext,
        *,
        opener: LinkOpener | None = None,
        rng: random.Random | None = None,
    ) -> None:
        super().__init__(ctx, config, rng=rng)
        self.config = config
        self._opener = opener if opener is not None else opener_from(ctx.services)
        # The built-in topic object when it is the default, so subscribers of Topics.PING1D
        # and this driver agree on one Topic value.
        self.topic = (
            Topics.PING1D
            if config.topic == Topics.PING1D.name
            else Topic(config.topic, RangeReading)
        )

    async def _open(self) -> ByteLink:
        return await self._opener(self.config.connect)

    async def _close(self, resource: ByteLink) -> None:
        await resource.aclose()

    async def _session(self, resource: ByteLink) -> None:
        client = PingClient(resource, PING1D_DEFINITIONS, self._clock, self._health)
        reader = asyncio.create_task(client.read_loop(), name=f"sensors.{self.name}.reader")
        try:
            await self._configure(client)
            await self._poll(client)
        finally:
            reader.cancel()
            await asyncio.gather(reader, return_exceptions=True)

    async def _setting(self, client: PingClient, message_id: int, fields: dict[str, int]) -> None:
        try:
            await client.command(message_id, fields, self.config.reply_timeout_s)
        except TimeoutError:
            # Not every firmware acks every setter; liveness is judged by the distance requests.
            self._health.timeout(f"no ack to message {message_id}")
            self._log.warning("sensor.setting_unacked", sensor=self.name, message_id=message_id)
        except PingNackError as exc:
            # an older firmware may refuse a setting; readings are still usable, so go on
            self._log.warning("sensor.setting_refused", sensor=self.name, error=str(exc))

    async def _configure(self, client: PingClient) -> None:
        c = self.config
        await self._setting(
            client,
            d.PING1D_SET_SPEED_OF_SOUND,
            {"speed_of_sound": round(c.speed_of_sound_m_s * 1000)},
        )
        await self._setting(
            client, d.PING1D_SET_PING_INTERVAL, {"ping_interval": round(c.interval_s * 1000)}
        )
        await self._setting(client, d.PING1D_SET_MODE_AUTO, {"mode_auto": int(c.auto_range)})
        if not c.auto_range:
            await self._setting(
                client,
                d.PING1D_SET_RANGE,
                {
                    "scan_start": round(c.scan_start_m * 1000),
                    "scan_length": round(c.scan_length_m * 1000),
                },
            )

    async def _poll(self, client: PingClient) -> None:
        c = self.config
        clock = self._clock
        missed = 0
        while True:
            # On the shared tick grid (rovapp.clock.next_tick), so the request goes out on a
            # wake-up the other periodic loops share; slow replies skip ticks, never burst.
            await clock.sleep_until(next_tick(clock.now(), c.interval_s))
            try:
                fields = await client.request(d.PING1D_DISTANCE, c.reply_timeout_s)
            except TimeoutError:
                client.resync()
                missed += 1
                self._health.timeout()
                if missed >= c.max_missed:
                    msg = f"{missed} requests without reply"
                    raise DeviceLostError(msg) from None
                continue
            except PingNackError as exc:
                self._reject(str(exc))
                continue
            missed = 0
            self._handle(fields, clock.now())
            self._health.maybe_publish()

    def _handle(self, fields: dict[str, Any], stamp: float) -> None:
        c = self.config
        distance_m = int(fields["distance"]) / 1000.0
        confidence_pct = int(fields["confidence"])
        if not 0 <= confidence_pct <= 100:
            self._reject(f"confidence {confidence_pct} % outside 0..100")
        elif confidence_pct / 100.0 < c.min_confidence:
            self._reject(f"confidence {confidence_pct} % below {c.min_confidence:.2f}")
        elif not c.min_distance_m <= distance_m <= c.max_distance_m:
            self._reject(
                f"distance {distance_m:.3f} m outside {c.min_distance_m}..{c.max_distance_m} m"
            )
        else:
            reading = RangeReading(stamp, distance_m, confidence_pct / 100.0, source=self.name)
            self._publish(self.topic, reading, stamp)
