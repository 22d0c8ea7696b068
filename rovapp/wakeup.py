"""A one-waiter wake-up: ends on whichever comes first, :meth:`Wakeup.set` or a deadline.

The control loop and the output stage are event-driven with a maximum period: the loop cycles as
soon as a sensor reading is published (low latency), and at the latest one period after its last
cycle (so a silent sensor is still noticed, and the mission clock still ticks). Waiting on an
event *or* a clock deadline with :func:`asyncio.wait_for` would create a task per wait; here the
clock's :meth:`~rovapp.clock.Clock.call_at` resolves the same future the event would, so a wait
costs one future and one timer handle, on the wall clock and in lockstep alike.
"""

from __future__ import annotations

import asyncio

from rovapp.clock import Clock

__all__ = ["Wakeup"]


class Wakeup:
    """A flag one task waits on; :meth:`set` is safe from any callback on the loop.

    Setting is level-triggered: a :meth:`set` while nobody waits is kept and ends the next wait
    at once, so an event between two waits is never lost.

    Args:
        clock: the clock deadlines are measured on.
    """

    __slots__ = ("_clock", "_flag", "_waiter", "sets")

    def __init__(self, clock: Clock) -> None:
        self._clock = clock
        self._flag = False
        self._waiter: asyncio.Future[None] | None = None
        #: How many times :meth:`set` was called (statistics).
        self.sets = 0

    def set(self) -> None:
        """Raise the flag and wake the waiter, if any."""
        self.sets += 1
        self._flag = True
        waiter = self._waiter
        if waiter is not None and not waiter.done():
            waiter.set_result(None)

    @property
    def is_set(self) -> bool:
        """True while a :meth:`set` has not yet been consumed by a wait."""
        return self._flag

    def _expire(self) -> None:
        waiter = self._waiter
        if waiter is not None and not waiter.done():
            waiter.set_result(None)

    async def wait_until(self, deadline: float) -> bool:
        """Wait for :meth:`set` or ``deadline``; clear the flag and return whether it was set.

        Always a scheduling point, even when the flag is already up or the deadline has passed.
        """
        if not self._flag and deadline > self._clock.now():
            waiter = asyncio.get_running_loop().create_future()
            self._waiter = waiter
            timer = self._clock.call_at(deadline, self._expire)
            try:
                await waiter
            finally:
                timer.cancel()
                self._waiter = None
        else:
            await asyncio.sleep(0)
        triggered = self._flag
        self._flag = False
        return triggered
