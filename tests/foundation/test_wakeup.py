"""The event-driven building blocks: Clock.call_at, Bus.watch and Wakeup (virtual and wall)."""

from __future__ import annotations

import asyncio

from rovapp.bus import Bus
from rovapp.clock import VirtualClock, WallClock
from rovapp.messages import DepthReading, HeadingReading, RangeReading, Topics
from rovapp.wakeup import Wakeup


async def test_virtual_call_at_runs_at_its_deadline_and_not_when_cancelled() -> None:
    clock = VirtualClock()
    fired: list[tuple[str, float]] = []
    clock.call_at(0.3, lambda: fired.append(("a", clock.now())))
    cancelled = clock.call_at(0.2, lambda: fired.append(("b", clock.now())))
    clock.call_at(0.1, lambda: fired.append(("c", clock.now())))
    cancelled.cancel()
    await clock.advance(0.25)
    assert fired == [("c", 0.1)]
    await clock.advance(0.25)
    assert fired == [("c", 0.1), ("a", 0.3)]
    clock.call_at(0.0, lambda: fired.append(("past", clock.now())))  # already due: soon
    await clock.settle()
    assert fired[-1] == ("past", 0.5)


async def test_wall_call_at_uses_the_monotonic_time_base() -> None:
    clock = WallClock()
    done = asyncio.Event()
    clock.call_at(clock.now() + 0.01, done.set)
    await asyncio.wait_for(done.wait(), 2.0)  # a real wall-clock timer: no virtual time here


async def test_watch_matches_names_and_patterns_including_later_topics() -> None:
    bus = Bus(VirtualClock())
    calls: list[str] = []
    bus.publish(Topics.HEADING, HeadingReading(0.0, 1.0, "t"))  # topic exists before the watch
    watch = bus.watch(["sensors.head*", "sensors.ping1d"], lambda: calls.append("hit"))
    bus.publish(Topics.HEADING, HeadingReading(0.0, 2.0, "t"))
    bus.publish(Topics.PING1D, RangeReading(0.0, 1.0, 1.0))  # first appears after the watch
    bus.publish(Topics.DEPTH, DepthReading(0.0, 1.0, 0.0, 20.0, "t"))  # not watched
    assert calls == ["hit", "hit"]
    watch.close()
    watch.close()  # idempotent
    bus.publish(Topics.HEADING, HeadingReading(0.0, 3.0, "t"))
    assert calls == ["hit", "hit"]


async def test_wakeup_ends_on_set_or_deadline_whichever_first() -> None:
    clock = VirtualClock()
    wake = Wakeup(clock)
    # A set while nobody waits is kept: the next wait returns at once, triggered.
    wake.set()
    assert wake.is_set
    assert await wake.wait_until(10.0) is True and clock.now() == 0.0
    # Nothing sets it: the deadline ends the wait, not triggered.
    task = asyncio.create_task(wake.wait_until(0.5))
    await clock.advance(0.4)
    assert not task.done()
    await clock.advance(0.2)
    assert task.done() and task.result() is False
    # A set during the wait ends it in that instant.
    task = asyncio.create_task(wake.wait_until(clock.now() + 1.0))
    await clock.advance(0.3)
    clock.call_at(clock.now(), wake.set)
    await clock.settle()
    assert task.done() and task.result() is True
    assert clock.pending == 0  # the deadline's timer was cancelled, not left behind
    # A past deadline is still a scheduling point and reports the flag.
    assert await wake.wait_until(0.0) is False
