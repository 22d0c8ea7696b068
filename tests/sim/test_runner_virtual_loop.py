"""The simulator runner on a virtual clock: frames as a chain of clock timers, as the task ran them.

``SimRunner._virtual_loop`` replaces the frame task's sleeps by clock timers in lockstep. It must
run the same frames at the same instants and fail as the task failed.
"""

from __future__ import annotations

import asyncio
import math

import pytest

from rovapp.clock import VirtualClock
from rovapp.sim.autopilot.constants import Mode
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


def _turn_rate_after(stall_s: float) -> float:
    """Yaw rate (deg/s) 4 s into a yaw-stick turn in ALT_HOLD, frames run every ``stall_s``."""
    clock = VirtualClock()
    runner = SimRunner(SimConfig(), clock, serve=False)
    autopilot = runner.autopilot
    t0 = 0.0
    runner._frame(t0, t0)
    boot = 20.0  # past the emulator's boot time, where it refuses to arm like ArduSub
    autopilot.arm(boot)
    autopilot.set_mode(Mode.ALT_HOLD)
    t = boot
    while t < boot + 4.0 - 1e-9:
        t += stall_s
        # the pilot's yaw stick, refreshed as a ground station would (at each frame it gets)
        autopilot.rc.override([1500, 1500, 1500, 1700, 1500, 1500, 1500, 1500], t)
        runner._frame(t, t0)
    return math.degrees(runner.sim.state.rates[2])


def test_a_stalled_frame_ticks_the_autopilot_through_the_stall() -> None:
    """A busy host wakes the real-time loop late; the vehicle must turn as it would have.

    ArduSub runs its rate loop on its own board whatever the companion does. The simulator
    catching up 0.5 s of physics with one autopilot tick would run that loop once on a stale
    state: the turn came out slower, which the dead-thruster detector read as a lost thruster.
    """
    smooth = _turn_rate_after(SimRunner(SimConfig(), VirtualClock(), serve=False).frame_dt)
    stalled = _turn_rate_after(0.5)
    assert smooth > 5.0  # 9.3 deg/s; one tick per 0.5 s stall turned it backwards at -38
    assert stalled == pytest.approx(smooth, rel=0.05)
