"""TaskSet: named tasks, failures logged, cancel() stops and awaits them all."""

from __future__ import annotations

import asyncio
from typing import Any

from rovapp.tasks import TaskSet


class _Log:
    def __init__(self) -> None:
        self.errors: list[tuple[str, dict[str, Any]]] = []

    def error(self, event: str, **fields: Any) -> None:
        self.errors.append((event, fields))


async def test_spawned_tasks_are_named_logged_on_failure_and_cancelled_together() -> None:
    log = _Log()
    tasks = TaskSet(log, "x failed")
    stopped: list[str] = []

    async def forever(name: str) -> None:
        try:
            await asyncio.Event().wait()
        finally:
            stopped.append(name)

    async def boom() -> None:
        raise RuntimeError("bad")

    tasks.spawn(forever("a"), "t.a")
    tasks.spawn(forever("b"), "t.b")
    tasks.spawn(boom(), "t.boom")
    await asyncio.sleep(0)
    await asyncio.sleep(0)
    assert len(tasks) == 2  # the failed one left the set ...
    assert log.errors == [("x failed", {"task": "t.boom", "error": "RuntimeError('bad')"})]
    assert {t.get_name() for t in asyncio.all_tasks()} >= {"t.a", "t.b"}
    await tasks.cancel()
    assert sorted(stopped) == ["a", "b"] and len(tasks) == 0
    await tasks.cancel()  # idempotent
