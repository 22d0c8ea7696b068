from __future__ import annotations

import asyncio
import contextvars

import pytest

from rovapp.clock import Clock, VirtualClock, WallClock, next_tick


def test_both_clocks_satisfy_protocol() -> None:
    assert isinstance(WallClock(), Clock)
    assert isinstance(VirtualClock(), Clock)


async def test_virtual_sleepers_wake_in_deadline_order() -> None:
    clock = VirtualClock(start=10.0)
    woke: list[tuple[str, float]] = []

    async def sleeper(name: str, delay: float) -> None:
        await clock.sleep(delay)
        woke.append((name, clock.now()))

    async with asyncio.TaskGroup() as tg:
        tg.create_task(sleeper("late", 2.0))
        tg.create_task(sleeper("early", 0.5))
        tg.create_task(sleeper("mid", 1.0))
        await clock.settle()
        assert clock.pending == 3
        await clock.advance(0.75)
        assert woke == [("early", 10.5)]
        assert clock.now() == 10.75
        await clock.advance(5.0)
    assert woke == [("early", 10.5), ("mid", 11.0), ("late", 12.0)]
    assert clock.now() == 15.75


async def test_virtual_periodic_loop_runs_exact_number_of_times() -> None:
    clock = VirtualClock()
    ticks: list[float] = []

    async def loop() -> None:
        t = clock.now()
        while True:
            ticks.append(clock.now())
            t += 0.1
            await clock.sleep_until(t)

    task = asyncio.create_task(loop(), name="test.loop")
    await clock.advance(1.0)
    task.cancel()
    with pytest.raises(asyncio.CancelledError):
        await task
    assert len(ticks) == 11  # t = 0.0, 0.1, ..., 1.0 inclusive
    assert ticks[-1] == pytest.approx(1.0)


async def test_a_woken_chain_settles_before_time_moves() -> None:
    # One instant's consequences (wake -> queue -> consumer) complete before the next instant.
    clock = VirtualClock()
    q: asyncio.Queue[float] = asyncio.Queue()
    seen: list[tuple[float, float]] = []

    async def producer() -> None:
        await clock.sleep(1.0)
        await q.put(clock.now())

    async def consumer() -> None:
        value = await q.get()
        seen.append((value, clock.now()))

    async with asyncio.TaskGroup() as tg:
        tg.create_task(producer())
        tg.create_task(consumer())
        await clock.advance(1.0)
        assert seen == [(1.0, 1.0)]


async def test_cancelled_sleeper_is_forgotten() -> None:
    clock = VirtualClock()
    task = asyncio.create_task(clock.sleep(1.0))
    await clock.settle()
    task.cancel()
    with pytest.raises(asyncio.CancelledError):
        await task
    assert clock.next_deadline() is None
    await clock.advance(2.0)
    assert clock.now() == 2.0


async def test_time_cannot_go_backwards() -> None:
    clock = VirtualClock(start=5.0)
    with pytest.raises(ValueError, match="backwards"):
        await clock.advance(-1.0)


async def test_sleep_in_the_past_returns_at_once() -> None:
    clock = VirtualClock(start=3.0)
    await clock.sleep_until(1.0)
    await clock.sleep(-2.0)
    assert clock.now() == 3.0


async def test_wake_next_steps_one_instant_at_a_time() -> None:
    clock = VirtualClock()
    woke: list[tuple[str, float]] = []

    async def sleeper(name: str, deadline: float) -> None:
        await clock.sleep_until(deadline)
        woke.append((name, clock.now()))

    async with asyncio.TaskGroup() as tg:
        for name, deadline in (("b", 0.5), ("a", 0.5), ("c", 2.0)):
            tg.create_task(sleeper(name, deadline))
        await clock.settle()
        assert clock.wake_next(1.0) is True  # both sleepers of t = 0.5, none later
        assert clock.now() == 0.5
        await clock.settle()
        assert woke == [("b", 0.5), ("a", 0.5)]  # ties in call order
        assert clock.wake_next(1.0) is False  # nothing more by 1.0: time moves to the target
        assert clock.now() == 1.0
        assert clock.wake_next(5.0) is True
        await clock.settle()
    assert woke[-1] == ("c", 2.0)


async def test_call_at_runs_once_in_its_context_and_not_after_cancel() -> None:
    var: contextvars.ContextVar[str] = contextvars.ContextVar("var", default="unset")
    clock = VirtualClock()
    ran: list[tuple[str, float, str]] = []
    var.set("armed")
    keep = clock.call_at(1.0, lambda: ran.append(("keep", clock.now(), var.get())))
    drop = clock.call_at(1.0, lambda: ran.append(("drop", clock.now(), var.get())))
    clock.call_at(0.0, lambda: ran.append(("now", clock.now(), var.get())))
    var.set("changed")
    assert drop.cancel() is True
    assert drop.cancel() is False  # already cancelled
    assert clock.pending == 1
    await clock.advance(2.0)
    assert ran == [("now", 0.0, "armed"), ("keep", 1.0, "armed")]
    assert keep.cancel() is False  # it ran


@pytest.mark.parametrize(
    ("now", "period", "expected"),
    [
        (0.0, 0.05, 0.05),  # on a tick: the next one, never the same instant again
        (0.01, 0.05, 0.05),
        (0.0499, 0.05, 0.05),
        (0.15 - 1e-12, 0.05, 0.2),  # a hair before a tick (float rounding) counts as on it
        (0.26, 0.1, 0.3),  # an overrun skips to the next tick, no burst
        (3.7, 0.0, 3.7),  # period 0: back to back
    ],
)
def test_next_tick(now: float, period: float, expected: float) -> None:
    assert next_tick(now, period) == pytest.approx(expected, abs=1e-12)


def test_periods_that_divide_each_other_share_ticks() -> None:
    # The supervisor (20 Hz), the Ping1D poll and link monitor (10 Hz), the sonar sector (5 Hz)
    # and the heartbeat (1 Hz) on the wall clock's large values: every slower tick is a 20 Hz
    # one, to well under the event loop's timer resolution.
    start = 123_456.789
    fast = {round(next_tick(start + 0.05 * i, 0.05), 6) for i in range(420)}
    for period in (0.1, 0.2, 0.25, 1.0):
        ticks = {round(next_tick(start + period * i, period), 6) for i in range(20)}
        assert ticks <= fast, period
