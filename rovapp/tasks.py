"""A named set of background tasks owned by one object, cancelled together on close.

The vehicle links run their reader, heartbeat and monitor loops as tasks of their own, inside
the app's ``vehicle`` stage task; this keeps them referenced (never fire-and-forget), named,
logged when they fail, and awaited on close.
"""

from __future__ import annotations

import asyncio
import contextlib
from collections.abc import Coroutine
from typing import Any

__all__ = ["TaskSet"]


class TaskSet:
    """Tasks started with :meth:`spawn`; :meth:`cancel` stops and awaits them all.

    Args:
        log: a structlog logger for tasks that end with an exception (``None``: not logged).
        event: the log event name of such a failure.
    """

    def __init__(self, log: Any = None, event: str = "task failed") -> None:
        self._tasks: set[asyncio.Task[None]] = set()
        self._log = log
        self._event = event

    def spawn(self, coro: Coroutine[Any, Any, None], name: str) -> None:
        """Run ``coro`` as a task named ``name``; it leaves the set when it ends."""
        task = asyncio.create_task(coro, name=name)
        self._tasks.add(task)
        task.add_done_callback(self._done)

    def _done(self, task: asyncio.Task[None]) -> None:
        self._tasks.discard(task)
        if self._log is not None and not task.cancelled() and task.exception() is not None:
            self._log.error(self._event, task=task.get_name(), error=repr(task.exception()))

    async def cancel(self) -> None:
        """Cancel every task and wait until each has ended. Idempotent."""
        tasks = list(self._tasks)
        for task in tasks:
            task.cancel()
        for task in tasks:
            with contextlib.suppress(asyncio.CancelledError):
                await task
        self._tasks.clear()

    def __len__(self) -> int:
        return len(self._tasks)
