"""A real-time runner on loopback with ephemeral ports, for tests with real clients."""

from __future__ import annotations

import asyncio
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager

from rovapp.clock import WallClock
from rovapp.sim.config import SimConfig
from rovapp.sim.endpoints_config import AutopilotSettings, EndpointsConfig
from rovapp.sim.runner import SimRunner

EPHEMERAL = EndpointsConfig(
    mavlink_udp_port=0,
    mavlink_udp_out=(),
    mavlink_tcp_port=0,
    ping1d_port=0,
    ping360_port=0,
    autopilot=AutopilotSettings(boot_time=0.0),
)


@asynccontextmanager
async def realtime_sim(
    endpoints: EndpointsConfig = EPHEMERAL, config: SimConfig | None = None
) -> AsyncIterator[SimRunner]:
    runner = SimRunner(config or SimConfig(), WallClock(), endpoints=endpoints)
    ready = asyncio.Event()
    async with asyncio.TaskGroup() as tg:
        tg.create_task(runner.run(ready), name="test.sim")
        async with asyncio.timeout(10):
            await ready.wait()
        try:
            yield runner
        finally:
            runner.stop()
