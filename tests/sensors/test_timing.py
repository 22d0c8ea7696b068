from __future__ import annotations

import asyncio

import pytest

from rovapp.clock import VirtualClock, WallClock
from rovapp.sensors.timing import wait_with_timeout


async def test_result_before_deadline_cancels_the_timer() -> None:
    clock = VirtualClock()
    fut: asyncio.Future[int] = asyncio.get_running_loop().create_future()
    waiter = asyncio.create_task(wait_with_timeout(clock, fut, 1.0), name="test.wait")
    await clock.advance(0.5)
    fut.set_result(7)
    await clock.settle()
    assert await waiter == 7
    assert clock.pending == 0  # no timer left sleeping on the clock


async def test_deadline_on_the_virtual_clock_cancels_the_work() -> None:
    clock = VirtualClock()
    fut: asyncio.Future[int] = asyncio.get_running_loop().create_future()
    waiter = asyncio.create_task(wait_with_timeout(clock, fut, 1.0), name="test.wait")
    await clock.advance(0.999)
    assert not waiter.done()
    await clock.advance(0.002)
    with pytest.raises(TimeoutError):
        await waiter
    assert fut.cancelled()


async def test_caller_cancelled_leaves_nothing_behind() -> None:
    clock = VirtualClock()
    fut: asyncio.Future[int] = asyncio.get_running_loop().create_future()
    waiter = asyncio.create_task(wait_with_timeout(clock, fut, 5.0), name="test.wait")
    await clock.settle()
    waiter.cancel()
    with pytest.raises(asyncio.CancelledError):
        await waiter
    assert fut.cancelled() and clock.pending == 0


async def test_wall_clock_path_returns_and_times_out() -> None:
    fut: asyncio.Future[str] = asyncio.get_running_loop().create_future()
    fut.set_result("ok")
    assert await wait_with_timeout(WallClock(), fut, 1.0) == "ok"
    never: asyncio.Future[str] = asyncio.get_running_loop().create_future()
    with pytest.raises(TimeoutError):
        await wait_with_timeout(WallClock(), never, 0.0)
