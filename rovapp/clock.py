"""One clock interface for every loop: wall time for real runs, virtual time for lockstep.

Library code never calls :func:`asyncio.sleep` with a wall-clock delay of its own; it asks the
injected :class:`Clock`. Against hardware or ``rovapp sim`` that is a :class:`WallClock`; in
``rovapp demo`` and in tests the simulator and the app share one :class:`VirtualClock` and the
simulator advances it, so a five-minute mission runs in seconds, deterministically.
"""

from __future__ import annotations

import asyncio
import contextvars
import heapq
import itertools
import math
import time
from collections.abc import Callable
from typing import Protocol, runtime_checkable

__all__ = ["Clock", "Timer", "VirtualClock", "WallClock", "next_tick"]

#: A ``now`` within this fraction of a period before a tick counts as on it (float rounding).
_TICK_SLACK = 1e-6


def next_tick(now: float, period: float) -> float:
    """The first multiple of ``period`` (counted from the clock's zero) after ``now``.

    Periodic loops sleep until their next tick rather than until ``last + period``, so that
    they share wake-ups: periods that divide one another (50 ms, 0.1 s, 0.2 s, 0.25 s, 1 s)
    land on the same instants, and the safety supervisor, the link monitor and heartbeat, the
    Ping1D poll, the sonar's sector start and the status writer wake the process together
    instead of once each (the Linux kernel's ``round_jiffies`` does this for its own timers).
    Every wake-up costs more than the work it does on an idle machine (``rovapp bench``'s
    ``wake`` section). A loop that overran skips to the next tick instead of bursting.

    ``period <= 0`` (back to back) returns ``now``.
    """
    if period <= 0.0:
        return now
    return (math.floor(now / period + _TICK_SLACK) + 1) * period


@runtime_checkable
class Timer(Protocol):
    """A pending :meth:`Clock.call_at` callback."""

    def cancel(self) -> object:
        """Do not run the callback (no effect once it ran)."""
        ...


@runtime_checkable
class Clock(Protocol):
    """Monotonic time source with sleeps, injected into every loop."""

    def now(self) -> float:
        """Return the current monotonic time in seconds."""
        ...

    async def sleep(self, delay: float) -> None:
        """Suspend the caller for ``delay`` seconds of this clock's time."""
        ...

    async def sleep_until(self, deadline: float) -> None:
        """Suspend the caller until :meth:`now` reaches ``deadline``."""
        ...

    def call_at(self, deadline: float, callback: Callable[[], None]) -> Timer:
        """Run ``callback`` (plain, quick, non-raising) from the event loop at ``deadline``.

        The building block of waits that end on whichever comes first, an event or a time
        (:class:`rovapp.wakeup.Wakeup`), without a task per wait.
        """
        ...


class WallClock:
    """The event loop's monotonic clock; used on the vehicle and against ``rovapp sim``."""

    __slots__ = ()

    def now(self) -> float:
        """Return :func:`time.monotonic` (the same source asyncio's loop uses)."""
        return time.monotonic()

    async def sleep(self, delay: float) -> None:
        """Sleep ``delay`` seconds of wall time (never negative)."""
        await asyncio.sleep(max(0.0, delay))

    async def sleep_until(self, deadline: float) -> None:
        """Sleep until the monotonic clock reaches ``deadline``."""
        await asyncio.sleep(max(0.0, deadline - self.now()))

    def call_at(self, deadline: float, callback: Callable[[], None]) -> Timer:
        """Schedule ``callback`` on the running loop (its time base is ``time.monotonic``)."""
        return asyncio.get_running_loop().call_at(deadline, callback)


class _Sleeper(Protocol):
    # what the heap holds: a sleeping task's future or a call_at timer
    def done(self) -> bool: ...
    def set_result(self, result: None, /) -> None: ...


class _VirtualTimer:
    """A :meth:`VirtualClock.call_at` callback waiting in the clock's heap.

    Lighter than the future it replaces (a future, a done-callback closure and, on cancel, a
    loop pass to run that closure for nothing): the app arms and cancels one per bounded wait
    (:class:`rovapp.wakeup.Wakeup`), ~120 a simulated second. Firing schedules the callback
    with ``call_soon`` in the context it was armed in, where the future's done-callback ran.
    """

    __slots__ = ("_callback", "_context", "_done", "_loop")

    def __init__(self, loop: asyncio.AbstractEventLoop, callback: Callable[[], None]) -> None:
        self._loop = loop
        self._callback = callback
        self._context = contextvars.copy_context()
        self._done = False

    def cancel(self) -> bool:
        """Do not run the callback; False if it already ran or was cancelled."""
        if self._done:
            return False
        self._done = True
        return True

    def done(self) -> bool:
        """Whether the timer fired or was cancelled."""
        return self._done

    def set_result(self, result: None, /) -> None:
        """Fire: run the callback on the loop's next pass (the clock reached the deadline)."""
        self._done = True
        self._loop.call_soon(self._callback, context=self._context)


class VirtualClock:
    """Virtual time that only moves when :meth:`advance` is awaited.

    Sleepers are kept in a heap ordered by deadline (ties in call order). :meth:`advance` wakes
    them one deadline at a time and lets the woken tasks run until the event loop has nothing
    ready, so every consequence of one instant (a sensor reading travelling through the bus,
    behaviours, arbiter and output stage) happens before time moves on. That makes lockstep runs
    deterministic for a given seed and lets tests replace every sleep by an explicit advance.

    Args:
        start: the initial time in seconds.
        settle_rounds: upper bound on event-loop passes per instant; a guard against a task that
            reschedules itself forever at the same instant.
    """

    def __init__(self, start: float = 0.0, *, settle_rounds: int = 1000) -> None:
        self._now = float(start)
        self._settle_rounds = settle_rounds
        self._sleepers: list[tuple[float, int, _Sleeper]] = []
        self._counter = itertools.count()

    def now(self) -> float:
        """Return the current virtual time in seconds."""
        return self._now

    @property
    def pending(self) -> int:
        """Number of tasks currently sleeping on this clock."""
        return sum(1 for _, _, fut in self._sleepers if not fut.done())

    def next_deadline(self) -> float | None:
        """Earliest deadline of a live sleeper, or ``None`` when nobody sleeps."""
        while self._sleepers and self._sleepers[0][2].done():
            heapq.heappop(self._sleepers)  # cancelled sleepers are dropped lazily
        return self._sleepers[0][0] if self._sleepers else None

    async def sleep(self, delay: float) -> None:
        """Sleep ``delay`` seconds of virtual time."""
        await self.sleep_until(self._now + max(0.0, delay))

    async def sleep_until(self, deadline: float) -> None:
        """Sleep until virtual time reaches ``deadline``; returns at once if it already has."""
        if deadline <= self._now:
            await asyncio.sleep(0)  # still a scheduling point, as on the wall clock
            return
        fut: asyncio.Future[None] = asyncio.get_running_loop().create_future()
        heapq.heappush(self._sleepers, (deadline, next(self._counter), fut))
        await fut

    def call_at(self, deadline: float, callback: Callable[[], None]) -> Timer:
        """Run ``callback`` when virtual time reaches ``deadline`` (soon, if it has already)."""
        timer = _VirtualTimer(asyncio.get_running_loop(), callback)
        if deadline <= self._now:
            timer.set_result(None)
        else:
            heapq.heappush(self._sleepers, (deadline, next(self._counter), timer))
        return timer  # a cancelled timer is dropped from the heap lazily

    async def advance(self, delta: float) -> None:
        """Move time forward by ``delta`` seconds, waking every sleeper due on the way."""
        if delta < 0:
            msg = f"virtual time cannot go backwards (delta={delta})"
            raise ValueError(msg)
        await self.advance_to(self._now + delta)

    async def advance_to(self, target: float) -> None:
        """Move time forward to ``target``, waking sleepers in deadline order."""
        await self.settle()
        while self.wake_next(target):
            await self.settle()

    def wake_next(self, target: float) -> bool:
        """One step of :meth:`advance_to`, without awaiting: wake the next instant's sleepers.

        If a sleeper is due at or before ``target``, move to the earliest such deadline,
        complete every sleeper due then (their tasks run on the event loop's next pass) and
        return True. Otherwise move to ``target`` and return False. A driver that calls this
        whenever the event loop has nothing ready advances time exactly as :meth:`advance_to`
        does (``rovapp.demo.lockstep`` does, from its event loop's selector).
        """
        sleepers = self._sleepers
        while sleepers and sleepers[0][2].done():
            heapq.heappop(sleepers)  # cancelled sleepers are dropped lazily
        if sleepers and sleepers[0][0] <= target:
            now = self._now = max(self._now, sleepers[0][0])
            while sleepers and sleepers[0][0] <= now:
                fut = heapq.heappop(sleepers)[2]
                if not fut.done():
                    fut.set_result(None)
            return True
        self._now = max(self._now, target)
        return False

    async def settle(self) -> None:
        """Yield to the event loop until no callback is ready (bounded by ``settle_rounds``)."""
        loop = asyncio.get_running_loop()
        for _ in range(self._settle_rounds):
            await asyncio.sleep(0)
            # CPython's loop keeps its ready callbacks in ``_ready``; other loops fall back to a
            # fixed number of passes, which is enough for the app's few hops per message.
            ready = getattr(loop, "_ready", None)
            if ready is not None and len(ready) == 0:
                return
        return
