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


async def test_coroutine_work_runs_in_the_callers_task() -> None:
    clock = VirtualClock()
    tasks: list[int] = []

    async def work() -> str:
        tasks.append(len(asyncio.all_tasks()))
        await clock.sleep(0.5)
        return "done"

    waiter = asyncio.create_task(wait_with_timeout(clock, work(), 1.0), name="test.wait")
    await clock.advance(0.6)
    assert await waiter == "done"
    assert tasks == [2]  # this test's task and the waiter: no task for the work or the timer
    assert clock.pending == 0


async def test_coroutine_work_past_the_deadline_is_cancelled() -> None:
    clock = VirtualClock()
    cancelled: list[bool] = []

    async def work() -> None:
        try:
            await clock.sleep(5.0)
        except asyncio.CancelledError:
            cancelled.append(True)
            raise

    waiter = asyncio.create_task(wait_with_timeout(clock, work(), 1.0), name="test.wait")
    await clock.advance(1.0)
    with pytest.raises(TimeoutError):
        await waiter
    assert cancelled == [True] and clock.pending == 0
    assert waiter.cancelling() == 0  # our own cancellation was taken back


async def test_reply_already_in_when_the_deadline_fires_wins() -> None:
    clock = VirtualClock()
    fut: asyncio.Future[int] = asyncio.get_running_loop().create_future()

    async def reply_at_deadline() -> None:
        await clock.sleep_until(1.0)
        fut.set_result(3)

    # The replier sleeps first, so at t = 1.0 it runs before the alarm's callback: the reply is
    # in when the deadline fires, and a reply that is in is never thrown away.
    replier = asyncio.create_task(reply_at_deadline(), name="test.reply")
    await clock.settle()
    waiter = asyncio.create_task(wait_with_timeout(clock, fut, 1.0), name="test.wait")
    await clock.settle()
    await clock.advance(1.0)
    await replier
    assert await waiter == 3
    assert waiter.cancelling() == 0
