"""The lockstep event loop: time moves when the loop idles; same events, same order.

:class:`rovapp.demo.lockstep.LockstepSelector` replaces the advancing task's settle passes by a
step of the virtual clock inside ``select`` and polls the descriptors only every few passes.
These tests check the promises that makes: the same sequence of events as
:meth:`VirtualClock.advance` on the standard loop (down to a short demo's summary), a thread's
result still delivered while time advances, a real blocking ``select`` when nothing is ready,
and polls at least every ``poll_every`` passes while the loop is busy.
"""

from __future__ import annotations

import asyncio
import selectors
import threading
from collections.abc import Awaitable, Callable
from typing import Any

import pytest

from rovapp.clock import VirtualClock
from rovapp.config import parse_config
from rovapp.demo import variants
from rovapp.demo.lockstep import (
    LockstepSelector,
    new_lockstep_loop,
    run_in_lockstep_loop,
    run_lockstep,
)

Advance = Callable[[VirtualClock, float], Awaitable[None]]


async def _scenario(advance: Advance) -> list[tuple[float, str]]:
    """Periodic sleepers, a chain through a queue, timers (one cancelled), a sleep(0) spinner."""
    clock = VirtualClock()
    log: list[tuple[float, str]] = []
    queue: asyncio.Queue[str] = asyncio.Queue()

    async def periodic(name: str, period: float) -> None:
        t = clock.now()
        while True:
            t += period
            await clock.sleep_until(t)
            log.append((clock.now(), name))
            if name == "b":
                queue.put_nowait(f"b@{clock.now():.3f}")

    async def consumer() -> None:
        while True:
            item = await queue.get()
            await asyncio.sleep(0)
            log.append((clock.now(), "got " + item))

    async def spinner() -> None:
        for i in range(5):
            await asyncio.sleep(0)
            log.append((clock.now(), f"spin {i}"))

    def timer(name: str) -> Callable[[], None]:
        return lambda: log.append((clock.now(), name))

    async with asyncio.TaskGroup() as tg:
        tasks = [
            tg.create_task(periodic("a", 0.01), name="a"),
            tg.create_task(periodic("b", 0.025), name="b"),
            tg.create_task(periodic("c", 0.1), name="c"),
            tg.create_task(consumer(), name="consumer"),
        ]
        clock.call_at(0.05, timer("timer 0.05"))
        clock.call_at(0.07, timer("cancelled")).cancel()
        clock.call_at(0.0, timer("timer now"))
        for step in range(30):
            if step == 10:
                tasks.append(tg.create_task(spinner(), name="spinner"))
            await advance(clock, 0.0137)
            log.append((clock.now(), "step"))
        for task in tasks:
            task.cancel()
    return log


async def _plain(clock: VirtualClock, delta: float) -> None:
    await clock.advance(delta)


async def _on_selector(clock: VirtualClock, delta: float) -> None:
    selector = _selector_of(asyncio.get_running_loop())
    await selector.advance_to(clock, clock.now() + delta)


def _selector_of(loop: asyncio.AbstractEventLoop) -> LockstepSelector:
    from rovapp.demo.lockstep import _SELECTORS  # the registry under test

    return _SELECTORS[loop]


def test_same_events_in_the_same_order_as_advance_on_the_standard_loop() -> None:
    expected = asyncio.run(_scenario(_plain))
    got = run_in_lockstep_loop(_scenario(_on_selector))
    assert len(expected) > 100
    assert "cancelled" not in {name for _, name in expected}
    assert {"timer now", "timer 0.05", "spin 4"} <= {name for _, name in expected}
    assert got == expected


def test_a_short_demo_gives_the_same_summary(shipped_config: dict[str, Any]) -> None:
    data = variants.apply(shipped_config, variants.start_overrides(2, shipped_config))
    loaded = parse_config(data, "config.toml")

    def summary(result: Any) -> dict[str, Any]:
        s = dict(result.summary)
        for key in ("wall_time_s", "real_time_factor"):
            s.pop(key)
        return s

    plain = asyncio.run(run_lockstep(loaded, max_sim_s=20.0, keep_trace=True))
    fast = run_in_lockstep_loop(run_lockstep(loaded, max_sim_s=20.0, keep_trace=True))
    assert summary(fast) == summary(plain)
    assert fast.trace.samples == plain.trace.samples
    assert fast.trace.activations == plain.trace.activations
    assert fast.runner.stats().frames == plain.runner.stats().frames


class _RecordingSelector(selectors.DefaultSelector):  # type: ignore[misc,valid-type]
    """The real selector, recording every timeout; optionally signals when asked to block."""

    def __init__(self, on_block: threading.Event | None = None) -> None:
        super().__init__()
        self.timeouts: list[float | None] = []
        self._on_block = on_block

    def select(self, timeout: float | None = None) -> list[tuple[selectors.SelectorKey, int]]:
        self.timeouts.append(timeout)
        if (timeout is None or timeout > 0.0) and self._on_block is not None:
            self._on_block.set()  # the worker thread may finish now: the loop is blocked
        return super().select(timeout)


def _loop_with(inner: selectors.BaseSelector, poll_every: int = 64) -> asyncio.AbstractEventLoop:
    selector = LockstepSelector(poll_every)
    selector._inner.close()
    selector._inner = inner
    return asyncio.SelectorEventLoop(selector)


def test_waiting_for_a_thread_or_a_wall_timer_blocks_in_select() -> None:
    blocked = threading.Event()
    inner = _RecordingSelector(on_block=blocked)

    def work() -> int:
        assert blocked.wait(timeout=30.0), "the loop never blocked in select"
        return 42

    async def main() -> int:
        return await asyncio.to_thread(work)

    loop = _loop_with(inner)
    try:
        assert loop.run_until_complete(main()) == 42
        # the same with a wall-clock timer pending: select waits for it (or for the thread)
        blocked.clear()
        timer = loop.call_later(3600.0, lambda: None)
        assert loop.run_until_complete(main()) == 42
        timer.cancel()
    finally:
        loop.close()
    assert None in inner.timeouts  # a real, blocking select, woken by the thread's completion
    assert any(t is not None and t > 3000.0 for t in inner.timeouts)  # the timer's wait


def test_a_threads_result_arrives_while_time_advances() -> None:
    release = threading.Event()

    async def main() -> tuple[bool, float]:
        clock = VirtualClock()
        selector = _selector_of(asyncio.get_running_loop())

        async def ticker() -> None:
            while True:
                await clock.sleep(0.01)
                if clock.now() >= 1.0:
                    release.set()  # the thread finishes once virtual time passed 1 s

        result = asyncio.ensure_future(asyncio.to_thread(lambda: release.wait(30.0)))
        async with asyncio.TaskGroup() as tg:
            tick = tg.create_task(ticker(), name="ticker")
            steps = 0
            while not result.done() and steps < 100_000:
                await selector.advance_to(clock, clock.now() + 1.0)
                steps += 1
            tick.cancel()
        return result.done() and result.result(), clock.now()

    delivered, now = run_in_lockstep_loop(main())
    assert delivered
    assert now >= 1.0


def test_a_busy_loop_polls_the_descriptors_every_poll_every_passes() -> None:
    inner = _RecordingSelector()

    async def spin(passes: int) -> None:
        for _ in range(passes):
            await asyncio.sleep(0)

    loop = _loop_with(inner, poll_every=8)
    try:
        before = len(inner.timeouts)
        loop.run_until_complete(spin(800))
        polls = inner.timeouts[before:]
    finally:
        loop.close()
    assert 800 // 8 - 2 <= len(polls) <= 800 // 8 + 2
    assert all(t == 0.0 for t in polls)


def test_one_advance_at_a_time_and_a_bad_poll_every() -> None:
    async def main() -> None:
        clock = VirtualClock()
        selector = _selector_of(asyncio.get_running_loop())
        first = asyncio.ensure_future(selector.advance_to(clock, 1.0))
        await asyncio.sleep(0)
        with pytest.raises(RuntimeError, match="already pending"):
            await selector.advance_to(clock, 2.0)
        await first
        assert clock.now() == 1.0

    run_in_lockstep_loop(main())
    with pytest.raises(ValueError, match="poll_every"):
        LockstepSelector(0)


def test_new_lockstep_loop_is_a_selector_loop_of_its_own() -> None:
    loop = new_lockstep_loop()
    try:
        assert isinstance(_selector_of(loop), LockstepSelector)
        assert loop.run_until_complete(asyncio.sleep(0, result="ok")) == "ok"
    finally:
        loop.close()
