"""The simulator runner on a virtual clock: frames as a chain of clock timers, as the task ran them.

``SimRunner._virtual_loop`` replaces the frame task's sleeps by clock timers in lockstep. It must
run the same frames at the same instants and fail as the task failed.
"""

from __future__ import annotations

import asyncio

import pytest

from rovapp.clock import VirtualClock
from rovapp.sim.config import SimConfig
from rovapp.sim.runner import SimRunner


async def test_frames_run_at_every_frame_time_and_stop_cleanly() -> None:
    clock = VirtualClock()
    runner = SimRunner(SimConfig(), clock, serve=False)
    seen: list[float] = []
    frame = runner._frame

    def record(now: float, t0: float) -> None:
        seen.append(now)
        frame(now, t0)

    runner._frame = record  # type: ignore[method-assign]
    ready = asyncio.Event()
    task = asyncio.create_task(runner.run(ready), name="test.sim")
    await ready.wait()
    await clock.advance(1.0)
    runner.stop()
    await clock.advance(runner.frame_dt)
    await task
    dt = runner.frame_dt
    assert seen == [k * dt for k in range(len(seen))]
    assert round(1.0 / dt) + 1 <= len(seen) <= round(1.0 / dt) + 2
    stats = runner.stats()
    assert stats.frames == len(seen)
    assert stats.lateness == (0.0,) * (len(seen) - 1)
    assert clock.next_deadline() is None  # the pending frame's timer is gone


async def test_a_failing_frame_fails_the_run() -> None:
    clock = VirtualClock()
    runner = SimRunner(SimConfig(), clock, serve=False)
    frame = runner._frame

    def fail_at_half_a_second(now: float, t0: float) -> None:
        if now >= 0.5:
            raise RuntimeError("frame broke")
        frame(now, t0)

    runner._frame = fail_at_half_a_second  # type: ignore[method-assign]
    task = asyncio.create_task(runner.run(), name="test.sim")
    await clock.advance(1.0)
    with pytest.raises(ExceptionGroup) as info:
        await task
    assert info.group_contains(RuntimeError, match="frame broke")
    assert clock.now() == 1.0
