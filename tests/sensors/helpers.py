"""Shared test helpers: a virtual-clock harness for drivers and fake simulation sources."""

from __future__ import annotations

import asyncio
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from rovapp.bus import Bus
from rovapp.clock import VirtualClock
from rovapp.plugins import PluginContext, SensorDriver


def nmea(body: str) -> bytes:
    """An NMEA 0183 sentence with its checksum and CRLF."""
    checksum = 0
    for ch in body.encode():
        checksum ^= ch
    return f"${body}*{checksum:02X}\r\n".encode()


def context(name: str, clock: VirtualClock | None = None) -> PluginContext:
    clock = clock if clock is not None else VirtualClock()
    return PluginContext(name=name, bus=Bus(clock), clock=clock)


@asynccontextmanager
async def running(driver: SensorDriver) -> AsyncIterator[asyncio.Event]:
    """Run ``driver`` in a named task; cancel and await it on exit."""
    ready = asyncio.Event()
    task = asyncio.create_task(driver.run(ready), name=f"test.{driver.name}")
    try:
        yield ready
    finally:
        task.cancel()
        results = await asyncio.gather(task, return_exceptions=True)
        assert isinstance(results[0], asyncio.CancelledError), results[0]


async def advance(clock: VirtualClock, seconds: float, step: float = 0.01) -> None:
    for _ in range(round(seconds / step)):
        await clock.advance(step)


@dataclass
class Reading:
    distance_m: float
    confidence: float
    valid: bool = True


class Ping1DSource:
    """A wall at a settable distance."""

    def __init__(self, distance_m: float = 2.0, confidence: float = 90.0) -> None:
        self.reading = Reading(distance_m, confidence)

    def ping1d(self) -> Reading:
        return self.reading


class WallEchoSource:
    """Ping360 echoes of a straight wall at ``distance_m``/cos(beam offset) with a noise floor."""

    def __init__(self, distance_m: float = 0.65, *, seed: int = 1) -> None:
        self.distance_m = distance_m
        self.rng = np.random.default_rng(seed)
        self.angles: list[int] = []

    def range_for(self, angle_grad: int) -> float:
        # paper angle 180° (port perpendicular) is head 270° = 300 grad on a bow-zero head
        offset_deg = abs(angle_grad * 0.9 - 270.0)
        return self.distance_m / float(np.cos(np.radians(offset_deg)))

    def ping360(
        self,
        angle_grad: int,
        *,
        sample_period_ticks: int,
        number_of_samples: int,
        gain_setting: int,
        transmit_frequency_khz: int = 750,
        speed_of_sound: float = 1500.0,
    ) -> npt.NDArray[np.uint8]:
        self.angles.append(angle_grad)
        r = np.arange(number_of_samples) * sample_period_ticks * 25e-9 * speed_of_sound / 2
        floor = self.rng.normal(20.0, 4.0, number_of_samples)
        wall = self.range_for(angle_grad)
        # a ringdown near the transducer (inside the blanking distance) and the wall echo
        ring = 200.0 * np.exp(-r / 0.05)
        echo = 180.0 * np.exp(-0.5 * ((r - wall) / 0.01) ** 2) * (r >= wall - 0.03)
        return np.clip(floor + ring + echo, 0, 255).astype(np.uint8)
