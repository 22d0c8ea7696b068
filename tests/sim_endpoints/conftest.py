"""Fixtures: a lockstep runner on a virtual clock with an in-memory GCS link."""

from __future__ import annotations

import asyncio
from collections.abc import AsyncIterator, Callable
from dataclasses import dataclass

import pytest

from rovapp.clock import VirtualClock
from rovapp.sim.config import SimConfig
from rovapp.sim.runner import SimRunner
from tests.sim_endpoints.gcs import Gcs


@dataclass
class Lockstep:
    clock: VirtualClock
    runner: SimRunner
    gcs: Gcs

    async def hold(
        self, seconds: float, send: Callable[[], None] | None = None, rate: float = 10.0
    ) -> None:
        """Advance virtual time, calling ``send`` (and a GCS heartbeat each second) meanwhile."""
        steps = round(seconds * rate)
        for i in range(steps):
            if send is not None:
                send()
            if i % round(rate) == 0:
                self.gcs.heartbeat()
            await self.clock.advance(1.0 / rate)
            self.gcs.pump()


async def _lockstep(config: SimConfig) -> AsyncIterator[Lockstep]:
    clock = VirtualClock()
    runner = SimRunner(config, clock, serve=False)
    ready = asyncio.Event()
    async with asyncio.TaskGroup() as tg:
        tg.create_task(runner.run(ready), name="test.sim")
        await ready.wait()
        gcs = Gcs(runner.memory_link("mavlink"))
        try:
            yield Lockstep(clock, runner, gcs)
        finally:
            runner.stop()


@pytest.fixture
async def lockstep() -> AsyncIterator[Lockstep]:
    async for ls in _lockstep(SimConfig()):
        yield ls
