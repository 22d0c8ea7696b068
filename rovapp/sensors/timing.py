"""Waiting on the injected clock with a deadline (``asyncio.timeout`` only knows wall time)."""

from __future__ import annotations

import asyncio
from collections.abc import Awaitable
from typing import TypeVar

from rovapp.clock import Clock, WallClock

__all__ = ["wait_with_timeout"]

T = TypeVar("T")


async def wait_with_timeout(clock: Clock, awaitable: Awaitable[T], within_s: float) -> T:
    """Await ``awaitable`` for at most ``within_s`` seconds of ``clock`` time.

    The work runs in the caller's own task (no task per wait): a timer from
    :meth:`~rovapp.clock.Clock.call_at` cancels the caller at the deadline and that
    cancellation becomes :class:`TimeoutError`, as :func:`asyncio.timeout` does for wall time
    (``Task.uncancel`` tells our cancellation from one aimed at the caller, which propagates
    unchanged). Nothing is left running behind the caller either way: a future being awaited
    is cancelled with the caller, and the timer is cancelled on every exit. A reply already in
    when the deadline fires wins.

    On a :class:`~rovapp.clock.WallClock` (the event loop's own time) this is plain
    :func:`asyncio.timeout`.

    Raises:
        TimeoutError: the clock reached the deadline first (the work was cancelled).
    """
    if type(clock) is WallClock:
        async with asyncio.timeout(within_s):
            return await awaitable
    task = asyncio.current_task()
    if task is None:
        msg = "wait_with_timeout must be awaited inside a task"
        raise RuntimeError(msg)
    work = awaitable if asyncio.isfuture(awaitable) else None
    cancelling = task.cancelling()
    fired = False

    def expire() -> None:
        nonlocal fired
        if work is not None and work.done():
            return  # a reply already in when the deadline fires is never thrown away
        fired = True
        task.cancel()

    timer = clock.call_at(clock.now() + max(0.0, within_s), expire)
    try:
        result = await awaitable
    except asyncio.CancelledError:
        if fired:
            if task.uncancel() <= cancelling:
                raise TimeoutError from None
        elif work is not None and work.cancelled() and task.cancelling() <= cancelling:
            # The work was cancelled by someone else, not the caller: as before, a timeout.
            raise TimeoutError from None
        raise
    finally:
        timer.cancel()
    if fired:
        task.uncancel()  # the work finished regardless: take our cancellation request back
    return result
