"""Recording → reading back → feeding a bus under a VirtualClock reproduces the inputs exactly."""

from __future__ import annotations

import asyncio
import contextlib
import math
from pathlib import Path

from rovapp.bus import Bus
from rovapp.clock import VirtualClock
from rovapp.messages import BehaviourCommand, Dof, SensorHealth, SensorState, SonarScan, Topics
from rovapp.ops.config import RecordingConfig
from rovapp.ops.recorder import Recorder
from rovapp.ops.replay import feed, read_recording


def _segments(directory: Path) -> list[Path]:
    return sorted(directory.glob("rovapp-*.mcap"))


async def test_round_trip_through_mcap_and_replay(tmp_path: Path) -> None:
    clock = VirtualClock(10.0)
    bus = Bus(clock)
    rec = Recorder(bus, clock, RecordingConfig(enabled=True), tmp_path, epoch_offset_s=0.0)
    ready = asyncio.Event()
    task = asyncio.create_task(rec.run(ready), name="test.recorder")
    async with asyncio.timeout(10):
        await ready.wait()
    sent = []
    for i in range(5):
        scan = SonarScan(clock.now(), (180.0, 172.0), (0.6 + i * 0.01, math.nan), (1.0, 0.0))
        health = SensorHealth(clock.now(), "sonar", SensorState.OK, 10.0, None, timeouts=i)
        bus.publish(Topics.SONAR, scan)
        bus.publish(Topics.HEALTH, health)
        bus.publish(Topics.BEHAVIOUR, BehaviourCommand(clock.now(), "edge", {Dof.SWAY: 0.3}))
        sent.append((clock.now(), scan, health))
        await clock.advance(0.05)
    task.cancel()
    with contextlib.suppress(asyncio.CancelledError):
        await task

    items = list(read_recording(_segments(tmp_path)))
    assert len(items) == 15
    command = next(i.message for i in items if i.topic is Topics.BEHAVIOUR)
    assert command.command == {Dof.SWAY: 0.3}  # enum keys come back as enums

    replay_clock = VirtualClock(0.0)
    replay_bus = Bus(replay_clock)
    seen: list[tuple[float, SonarScan]] = []
    health_seen: list[SensorHealth] = []
    sonar = replay_bus.queue(Topics.SONAR, "t", 16)
    health_q = replay_bus.queue(Topics.HEALTH, "t", 16)

    async def consume() -> None:
        async for scan in sonar:
            seen.append((replay_clock.now(), scan))

    consumer = asyncio.create_task(consume(), name="test.consume")
    count = await feed(replay_bus, replay_clock, items)
    assert count == 10  # sonar + health; the behaviour commands are outputs, not fed
    while (h := health_q.poll()) is not None:
        health_seen.append(h)
    sonar.close()
    await consumer
    assert [t for t, _ in seen] == [t for t, _, _ in sent]  # exact clock floats, via the stamps
    for (_, got), (_, want, _) in zip(seen, sent, strict=True):
        assert got.stamp == want.stamp and got.ranges_m[0] == want.ranges_m[0]
        assert math.isnan(got.ranges_m[1])
    assert health_seen == [h for _, _, h in sent]
