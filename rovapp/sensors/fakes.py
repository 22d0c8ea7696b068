"""Fakes of the sensor transports, shipped in the package and fed with bytes (not mocks).

* :class:`FakeByteLink` — a :class:`~rovapp.sensors.links.ByteLink` whose received bytes are
  whatever the test feeds (``feed``) or a responder returns per sent message; it can be "unplugged"
  (``fail``). :class:`ChunkResponder` answers each send with the next scripted chunk (or silence).
* :class:`DeviceCoreLink` — a link to any sans-I/O device core (``feed``/``tick``/``drain``/
  ``next_release``, e.g. the simulator's Ping1D and Ping360 cores), releasing replies when the
  core says they are due on the injected clock.
* :class:`FakeOpener` — hands out prepared links (or raises) per open, recording the URIs.
* :class:`FakeMS5837` — the MS5837-30BA's I2C command set over a PROM and raw ADC values; by
  default the datasheet's worked example.
"""

from __future__ import annotations

import asyncio
from collections import deque
from collections.abc import Callable, Hashable, Iterable, Sequence
from typing import Protocol

from rovapp.clock import Clock
from rovapp.sensors.links import ByteLink, LinkClosedError
from rovapp.sensors.ms5837 import crc4
from rovapp.sensors.timing import wait_with_timeout

__all__ = [
    "DATASHEET_D1",
    "DATASHEET_D2",
    "DATASHEET_PROM",
    "ChunkResponder",
    "DeviceCore",
    "DeviceCoreLink",
    "FakeByteLink",
    "FakeMS5837",
    "FakeOpener",
]

Responder = Callable[[bytes], Iterable[bytes]]


class FakeByteLink:
    """A byte link fed by the test.

    Args:
        responder: called with every sent message; the chunks it returns are received next.
    """

    def __init__(self, responder: Responder | None = None) -> None:
        self._responder = responder
        self._chunks: deque[bytes] = deque()
        self._waiter: asyncio.Future[None] | None = None
        self._error: LinkClosedError | None = None
        self.sent: list[bytes] = []
        self.closed = False

    def feed(self, *chunks: bytes) -> None:
        """Make ``chunks`` arrive, in order."""
        self._chunks.extend(c for c in chunks if c)
        self._wake()

    def fail(self, reason: str = "unplugged") -> None:
        """Break the link: the reader and the next send raise :class:`LinkClosedError`."""
        self._error = LinkClosedError(reason)
        self._wake()

    def _wake(self) -> None:
        if self._waiter is not None and not self._waiter.done():
            self._waiter.set_result(None)

    def _check(self) -> None:
        if self._error is not None:
            raise self._error
        if self.closed:
            raise LinkClosedError("closed")

    async def send(self, data: bytes) -> None:
        """Record ``data`` and feed the responder's answer."""
        self._check()
        self.sent.append(bytes(data))
        if self._responder is not None:
            self.feed(*self._responder(bytes(data)))

    async def _wait(self) -> None:
        self._waiter = asyncio.get_running_loop().create_future()
        try:
            await self._waiter
        finally:
            self._waiter = None

    async def receive(self) -> bytes:
        """The next fed chunk."""
        while not self._chunks:
            self._check()
            await self._wait()
        return self._chunks.popleft()

    async def aclose(self) -> None:
        """Close (idempotent)."""
        self.closed = True
        self._wake()


class ChunkResponder:
    """Answers the n-th sent message with the n-th scripted item.

    Each item is ``bytes`` (one chunk), a sequence of chunks, or ``None`` (silence). After the
    script, ``then`` (a responder) answers, or nothing does.
    """

    def __init__(
        self, script: Iterable[bytes | Sequence[bytes] | None], then: Responder | None = None
    ) -> None:
        self._script = deque(script)
        self._then = then

    def __call__(self, sent: bytes) -> list[bytes]:
        """The chunks answering ``sent``."""
        if not self._script:
            return list(self._then(sent)) if self._then is not None else []
        item = self._script.popleft()
        if item is None:
            return []
        return [item] if isinstance(item, bytes | bytearray) else list(item)


class DeviceCore(Protocol):
    """A sans-I/O device: bytes in with a time, bytes out when due."""

    def feed(self, data: bytes, now: float, link: Hashable = None) -> None:
        """Take bytes received at ``now``."""
        ...

    def tick(self, now: float) -> None:
        """Release what is due at ``now``."""
        ...

    def drain(self) -> list[bytes]:
        """Return the released bytes."""
        ...

    def next_release(self) -> float | None:
        """When the next queued reply is due."""
        ...


class DeviceCoreLink(FakeByteLink):
    """A link to a sans-I/O device core, with replies released on the core's schedule.

    Args:
        core: the device.
        clock: the clock replies are timed on.
        mute: while true the device hears nothing (a device that went silent).
    """

    def __init__(self, core: DeviceCore, clock: Clock) -> None:
        super().__init__()
        self.core = core
        self._clock = clock
        self.mute = False

    def _pump(self) -> None:
        self.core.tick(self._clock.now())
        self.feed(*self.core.drain())

    async def send(self, data: bytes) -> None:
        """Hand ``data`` to the device."""
        self._check()
        self.sent.append(bytes(data))
        if not self.mute:
            self.core.feed(bytes(data), self._clock.now())
            self.feed(*self.core.drain())

    async def receive(self) -> bytes:
        """The next chunk the device sends, waiting on the clock for timed replies."""
        while not self._chunks:
            self._check()
            due = self.core.next_release()
            if due is None:
                await self._wait()
                continue
            try:
                await wait_with_timeout(
                    self._clock, self._wait(), max(0.0, due - self._clock.now())
                )
            except TimeoutError:
                self._pump()
        return self._chunks.popleft()


class FakeOpener:
    """A link opener that hands out prepared links, or raises prepared errors, in order.

    Args:
        links: what each open returns (a link) or raises (an exception). When exhausted,
            ``factory`` makes the next link; without one, opening fails like a missing device.
        factory: makes a fresh link per open after ``links``.
    """

    def __init__(
        self,
        links: Iterable[ByteLink | BaseException] = (),
        factory: Callable[[], ByteLink] | None = None,
    ) -> None:
        self._links = deque(links)
        self._factory = factory
        self.opened: list[str] = []

    async def __call__(self, uri: str) -> ByteLink:
        """Open the next prepared link for ``uri``."""
        self.opened.append(uri)
        if self._links:
            item = self._links.popleft()
            if isinstance(item, BaseException):
                raise item
            return item
        if self._factory is not None:
            return self._factory()
        msg = f"{uri}: no such device"
        raise LinkClosedError(msg)


def _with_crc(words: Sequence[int]) -> tuple[int, ...]:
    w = list(words)
    w[0] = (w[0] & 0x0FFF) | (crc4(w) << 12)
    return tuple(w)


#: PROM of the datasheet's worked example (C1..C6), C0 = version 0x1A (30BA26) with its CRC.
DATASHEET_PROM: tuple[int, ...] = _with_crc((0x1A << 5, 34982, 36352, 20328, 22354, 26646, 26146))
#: Raw ADC values of the datasheet's worked example (→ 19.81 °C, 3999.8 mbar).
DATASHEET_D1 = 4958179
DATASHEET_D2 = 6815414


class FakeMS5837:
    """An MS5837-30BA on a fake I2C bus, byte-exact in its command set.

    Commands: reset 0x1E; PROM read 0xA0 + 2·i (two bytes, MSB first); convert D1 0x40 + 2·osr,
    D2 0x50 + 2·osr; ADC read 0x00 (three bytes, MSB first). As on the real part, an ADC read
    without a preceding conversion (or a second read of one) returns 0.

    Attributes:
        prom: the seven PROM words.
        d1: raw pressure value the next D1 conversion yields.
        d2: raw temperature value the next D2 conversion yields.
        unplugged: while true every transfer raises ``OSError`` (no ACK).
    """

    def __init__(
        self,
        prom: Sequence[int] = DATASHEET_PROM,
        d1: int = DATASHEET_D1,
        d2: int = DATASHEET_D2,
    ) -> None:
        self.prom = tuple(prom)
        self.d1 = d1
        self.d2 = d2
        self.unplugged = False
        self.commands: list[int] = []
        self._adc: int | None = None
        self.closed = False

    def _check(self) -> None:
        if self.unplugged:
            raise OSError(121, "Remote I/O error")

    async def write_byte(self, value: int) -> None:
        """A command byte."""
        self._check()
        self.commands.append(value)
        if 0x40 <= value <= 0x4A:
            self._adc = self.d1
        elif 0x50 <= value <= 0x5A:
            self._adc = self.d2
        elif value == 0x1E:
            self._adc = None

    async def read_block(self, register: int, length: int) -> bytes:
        """PROM or ADC read."""
        self._check()
        if 0xA0 <= register <= 0xAC and length == 2:
            return self.prom[(register - 0xA0) // 2].to_bytes(2, "big")
        if register == 0x00 and length == 3:
            value, self._adc = self._adc or 0, None
            return (value & 0xFFFFFF).to_bytes(3, "big")
        raise OSError(5, f"unexpected read of {length} bytes at {register:#x}")

    async def aclose(self) -> None:
        """Close."""
        self.closed = True
