"""Standalone NMEA 0183 heading sensor (HDT / HDG / HDM sentences) over serial or UDP."""

from __future__ import annotations

import asyncio
import random
from typing import Any, ClassVar, Final

import pynmea2
from pydantic import Field, field_validator

from rovapp.messages import HeadingReading, Topics
from rovapp.plugins import PluginContext
from rovapp.sensors.base import DeviceLostError, SupervisedConfig, SupervisedDriver
from rovapp.sensors.links import ByteLink, LinkOpener, opener_from
from rovapp.sensors.timing import wait_with_timeout
from rovapp.sensors.uri import check_connect_uri

__all__ = ["NmeaCompass", "NmeaCompassConfig", "NmeaLineSplitter"]

#: NMEA 0183 allows 82 characters per sentence; longer "lines" are noise.
MAX_LINE: Final = 82
_SENTENCES: Final = ("HDT", "HDG", "HDM")


class NmeaLineSplitter:
    """Bytes in, complete lines out; overlong or undecodable lines are dropped and counted."""

    __slots__ = ("_buf", "dropped")

    def __init__(self) -> None:
        self._buf = bytearray()
        self.dropped = 0

    def feed(self, data: bytes) -> list[str]:
        """Append ``data``; return each finished line without its terminator."""
        buf = self._buf
        buf += data
        lines: list[str] = []
        while (end := buf.find(b"\n")) >= 0:
            raw = bytes(buf[:end]).strip(b"\r\x00 ")
            del buf[: end + 1]
            start = raw.rfind(b"$")  # noise before a sentence start is not part of it
            if start < 0 or len(raw) - start > MAX_LINE:
                self.dropped += bool(raw)
                continue
            try:
                lines.append(raw[start:].decode("ascii"))
            except UnicodeDecodeError:
                self.dropped += 1
        if len(buf) > MAX_LINE:  # no terminator in sight: keep only a possible sentence start
            start = buf.rfind(b"$")
            self.dropped += 1
            del buf[: start if start >= 0 else len(buf)]
            if len(buf) > MAX_LINE:
                buf.clear()
        return lines


class NmeaCompassConfig(SupervisedConfig):
    """``[sensors.<name>]`` of ``plugin = "compass_nmea"``."""

    connect: str = Field(
        "serial:/dev/ttyUSB0:4800", description="serial:DEVICE:BAUD (NMEA 4800) or udp:HOST:PORT"
    )
    sentences: tuple[str, ...] = Field(
        _SENTENCES, min_length=1, description="accepted sentence types, any of HDT, HDG, HDM"
    )
    require_checksum: bool = Field(True, description="reject sentences without a *hh checksum")
    offset_deg: float = Field(
        0.0, ge=-180.0, le=180.0, description="added to the heading (mount alignment), °"
    )
    timeout_s: float = Field(2.0, gt=0.0, le=60.0, description="longest silence, s")
    max_missed: int = Field(
        3, ge=1, le=1000, description="consecutive silent timeouts before the sensor is 'lost'"
    )

    @field_validator("connect")
    @classmethod
    def _connect(cls, value: str) -> str:
        return check_connect_uri(value, ("serial", "udp"))

    @field_validator("sentences")
    @classmethod
    def _sentences(cls, value: tuple[str, ...]) -> tuple[str, ...]:
        bad = sorted(set(value) - set(_SENTENCES))
        if bad:
            msg = f"unsupported sentence types {bad}; use HDT, HDG or HDM"
            raise ValueError(msg)
        return value


class NmeaCompass(SupervisedDriver[ByteLink]):
    """Heading in degrees [0, 360) on ``Topics.HEADING``, source ``nmea.<TYPE>``.

    Args:
        config: validated config.
        ctx: plugin context; ``ctx.services["sensors.link_opener"]`` may inject a link opener.
        opener: link opener overriding the context's.
        rng: backoff jitter source.
    """

    Config: ClassVar[type[NmeaCompassConfig]] = NmeaCompassConfig

    def __init__(
        self,
        config: NmeaCompassConfig,
        ctx: PluginContext,
        *,
        opener: LinkOpener | None = None,
        rng: random.Random | None = None,
    ) -> None:
        super().__init__(ctx, config, rng=rng)
        self.config = config
        self._opener = opener if opener is not None else opener_from(ctx.services)
        self._accept = frozenset(config.sentences)
        #: Lines that were not a usable heading sentence (noise, other talkers, bad fields).
        self.ignored = 0

    async def _open(self) -> ByteLink:
        return await self._opener(self.config.connect)

    async def _close(self, resource: ByteLink) -> None:
        await resource.aclose()

    async def _session(self, resource: ByteLink) -> None:
        c = self.config
        splitter = NmeaLineSplitter()
        missed = 0
        # UDP delivers nothing until we have sent once when the sender waits for clients
        if c.connect.startswith("udp:"):
            await resource.send(b"\r\n")
        while True:
            deadline = self._clock.now() + c.timeout_s
            got_heading = False
            while not got_heading:
                left = deadline - self._clock.now()
                if left <= 0:
                    break
                try:
                    chunk = await wait_with_timeout(self._clock, resource.receive(), left)
                except TimeoutError:
                    break
                for line in splitter.feed(chunk):
                    got_heading |= self.handle_line(line, self._clock.now())
                await asyncio.sleep(0)  # a flood of bytes must not starve the loop
            if got_heading:
                missed = 0
            else:
                missed += 1
                self._health.timeout("no heading sentence")
                if missed >= c.max_missed:
                    msg = f"no heading sentence for {missed * c.timeout_s:.1f} s"
                    raise DeviceLostError(msg)
            self._health.maybe_publish()

    def handle_line(self, line: str, stamp: float) -> bool:
        """Parse one sentence; publish its heading if valid. Returns whether it published."""
        if self.config.require_checksum and (len(line) < 4 or line[-3] != "*"):
            self.ignored += 1  # no checksum at all: not a corrupted one, just not trusted
            return False
        try:
            msg: Any = pynmea2.parse(line, check=self.config.require_checksum)
        except pynmea2.ChecksumError:
            self._health.bad_checksums += 1
            return False
        except (pynmea2.ParseError, ValueError, AttributeError, TypeError):
            self.ignored += 1
            return False
        kind = getattr(msg, "sentence_type", "")
        if kind not in self._accept:
            self.ignored += 1
            return False
        try:
            heading = float(msg.heading)
            deviation = 0.0
            if kind == "HDG" and msg.deviation not in (None, ""):
                # HDG carries the raw sensor heading; deviation (E positive) corrects it
                deviation = float(msg.deviation) * (-1.0 if msg.dev_dir == "W" else 1.0)
        except (TypeError, ValueError):
            self._reject(f"{kind} without a numeric heading")
            return False
        if not 0.0 <= heading <= 360.0 or not -180.0 <= deviation <= 180.0:
            self._reject(f"{kind} heading {heading} outside 0..360")
            return False
        heading += deviation
        heading = (heading + self.config.offset_deg) % 360.0
        self._publish(Topics.HEADING, HeadingReading(stamp, heading, f"nmea.{kind}"), stamp)
        return True
