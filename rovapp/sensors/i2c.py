"""I2C transport: smbus2's blocking calls run in worker threads behind a bounded limiter.

smbus2 is synchronous (an ioctl per transfer), so every call is offloaded with
:func:`asyncio.to_thread`; a process-wide :class:`ThreadLimiter` bounds how many run at once so
a hung bus cannot eat the default executor that the rest of the app shares.
"""

from __future__ import annotations

import asyncio
from collections.abc import Awaitable, Callable
from typing import Any, Protocol, TypeVar

from rovapp.sensors.uri import parse_connect_uri

__all__ = [
    "I2C_OPENER_SERVICE",
    "I2CDevice",
    "I2COpener",
    "SMBusDevice",
    "ThreadLimiter",
    "i2c_opener_from",
    "open_i2c",
]

T = TypeVar("T")

#: ``PluginContext.services`` key under which an :data:`I2COpener` may be injected.
I2C_OPENER_SERVICE = "sensors.i2c_opener"


class I2CDevice(Protocol):
    """One device on an I2C bus, in the terms the MS5837 needs."""

    async def write_byte(self, value: int) -> None:
        """Send a one-byte command.

        Raises:
            OSError: the transfer failed (no ACK: unplugged or wrong address).
        """
        ...

    async def read_block(self, register: int, length: int) -> bytes:
        """Write ``register`` then read ``length`` bytes.

        Raises:
            OSError: the transfer failed.
        """
        ...

    async def aclose(self) -> None:
        """Release the bus (idempotent)."""
        ...


#: Opens the I2C device an ``i2c:BUS:ADDR`` URI names.
I2COpener = Callable[[str], Awaitable[I2CDevice]]


class ThreadLimiter:
    """At most ``limit`` blocking calls in worker threads at once.

    Args:
        limit: concurrent threads allowed.
    """

    def __init__(self, limit: int = 2) -> None:
        self._sem = asyncio.Semaphore(limit)

    async def run(self, func: Callable[..., T], *args: Any) -> T:
        """Run ``func(*args)`` in a worker thread once a slot is free."""
        async with self._sem:
            return await asyncio.to_thread(func, *args)


_LIMITER: ThreadLimiter | None = None


def _default_limiter() -> ThreadLimiter:
    global _LIMITER  # noqa: PLW0603 - one limiter per process bounds all I2C threads together
    if _LIMITER is None:
        _LIMITER = ThreadLimiter(2)
    return _LIMITER


class SMBusDevice:
    """An smbus2 bus handle bound to one address. Use :meth:`open`."""

    def __init__(self, bus: Any, address: int, limiter: ThreadLimiter) -> None:
        self._bus = bus
        self.address = address
        self._limiter = limiter

    @classmethod
    async def open(
        cls, bus: int, address: int, limiter: ThreadLimiter | None = None
    ) -> SMBusDevice:
        """Open ``/dev/i2c-<bus>`` (in a thread: it is a blocking open).

        Raises:
            OSError: the bus does not exist or is not permitted.
        """
        import smbus2  # noqa: PLC0415 - only needed on real hardware

        limiter = limiter if limiter is not None else _default_limiter()
        handle = await limiter.run(smbus2.SMBus, bus)
        return cls(handle, address, limiter)

    async def write_byte(self, value: int) -> None:
        """Send a one-byte command."""
        await self._limiter.run(self._bus.write_byte, self.address, value)

    async def read_block(self, register: int, length: int) -> bytes:
        """Read ``length`` bytes from ``register``."""
        data = await self._limiter.run(
            self._bus.read_i2c_block_data, self.address, register, length
        )
        return bytes(data)

    async def aclose(self) -> None:
        """Close the bus handle."""
        bus, self._bus = self._bus, None
        if bus is not None:
            await self._limiter.run(bus.close)


async def open_i2c(uri: str) -> I2CDevice:
    """Open the device an ``i2c:BUS:ADDR`` URI names.

    Raises:
        OSError: the bus cannot be opened.
        ValueError: the URI is not an ``i2c:`` URI.
    """
    spec = parse_connect_uri(uri)
    if spec.kind != "i2c":
        msg = f"{uri!r} is not an i2c: URI"
        raise ValueError(msg)
    return await SMBusDevice.open(spec.bus, spec.address)


def i2c_opener_from(services: object) -> I2COpener:
    """The injected I2C opener from a ``services`` mapping, else :func:`open_i2c`."""
    getter = getattr(services, "get", None)
    found = getter(I2C_OPENER_SERVICE) if getter is not None else None
    return found if callable(found) else open_i2c
