"""Shared helpers of the vehicle tests: virtual time, the fake autopilot, recorded vectors."""

from __future__ import annotations

import asyncio
import gzip
import json
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest

from rovapp.bus import Bus
from rovapp.clock import VirtualClock
from rovapp.testing import advance_until as run_until  # noqa: F401 - the tests import it here
from rovapp.vehicle import VehicleConfig, VehicleLink
from rovapp.vehicle.fakes import FakeArduSub
from rovapp.vehicle.transports import MemoryTransport, memory_pair

DATA = Path(__file__).parent / "data"


def load_records(name: str) -> list[dict[str, Any]]:
    """Records of a cut-down contract transcript (see data/make_fixture.py)."""
    with gzip.open(DATA / name, "rt") as f:
        return [json.loads(line) for line in f]


@pytest.fixture(scope="session")
def received() -> list[dict[str, Any]]:
    return load_records("ardusub-received-core.jsonl.gz")


@pytest.fixture(scope="session")
def sent() -> list[dict[str, Any]]:
    return load_records("ardusub-sent-core.jsonl.gz")


@dataclass
class Rig:
    """A link connected to a FakeArduSub over an in-memory pair, on virtual time."""

    clock: VirtualClock
    bus: Bus
    fake: FakeArduSub
    link: VehicleLink
    app_end: MemoryTransport
    vehicle_end: MemoryTransport
    tasks: list[asyncio.Task[None]] = field(default_factory=list)


@asynccontextmanager
async def fake_rig(
    config: VehicleConfig | None = None, fake: FakeArduSub | None = None
) -> AsyncIterator[Rig]:
    clock = VirtualClock()
    bus = Bus(clock)
    app_end, vehicle_end = memory_pair(keep_sent=True)
    fake = fake if fake is not None else FakeArduSub()
    server = asyncio.create_task(fake.serve(vehicle_end, clock), name="test.fake-ardusub")
    link = VehicleLink(config or VehicleConfig(), bus, clock, transport=app_end)
    rig = Rig(clock, bus, fake, link, app_end, vehicle_end)
    try:
        async with link:
            try:
                yield rig
            finally:
                # A failed test can leave an output stage running; its stop sequence needs
                # virtual time to finish, so cancel it and advance until it has.
                for task in rig.tasks:
                    task.cancel()
                for _ in range(200):
                    if all(t.done() for t in rig.tasks):
                        break
                    await clock.advance(0.05)
    finally:
        server.cancel()
        await asyncio.gather(server, return_exceptions=True)
