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

    The work and a clock timer race; the loser is cancelled and awaited, so nothing is left
    running behind the caller (also when the caller itself is cancelled).

    On a :class:`~rovapp.clock.WallClock` (the event loop's own time) this is plain
    :func:`asyncio.timeout`, which costs no extra task per wait.

    Raises:
        TimeoutError: the clock reached the deadline first (the work was cancelled).
    """
    if type(clock) is WallClock:
        async with asyncio.timeout(within_s):
            return await awaitable
    work = asyncio.ensure_future(awaitable)
    timer = asyncio.ensure_future(clock.sleep(within_s))
    try:
        await asyncio.wait((work, timer), return_when=asyncio.FIRST_COMPLETED)
    finally:
        for task in (work, timer):
            if not task.done():
                task.cancel()
        await asyncio.gather(work, timer, return_exceptions=True)
    if work.cancelled() or not work.done():
        raise TimeoutError
    return work.result()
