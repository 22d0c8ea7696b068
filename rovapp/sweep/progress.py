"""The sweep's progress bar: runs done and failed, elapsed time and the estimated time left."""

from __future__ import annotations

from types import TracebackType
from typing import Any

__all__ = ["SweepProgress"]


class SweepProgress:
    """A rich progress bar on standard error (a context manager); ``enabled`` False: silent.

    Args:
        total: runs this sweep will make (cells already done are not counted).
        skipped: cells already done by an earlier run of the sweep (shown, not counted).
        enabled: draw the bar at all.
        label: the bar's name (``sweep``; ``tune`` counts trials, failed: pruned or failed).
        unit: what is counted.
    """

    def __init__(
        self,
        total: int,
        skipped: int = 0,
        *,
        enabled: bool = True,
        label: str = "sweep",
        unit: str = "runs",
    ) -> None:
        self.label = label
        self.unit = unit
        self.total = total
        self.skipped = skipped
        self.enabled = enabled
        self.done = 0
        self.failed = 0
        self._progress: Any = None
        self._task: Any = None

    def __enter__(self) -> SweepProgress:
        if self.enabled:
            from rich.console import Console
            from rich.progress import (
                BarColumn,
                MofNCompleteColumn,
                Progress,
                TextColumn,
                TimeElapsedColumn,
                TimeRemainingColumn,
            )

            self._progress = Progress(
                TextColumn(f"[bold]{self.label}"),
                BarColumn(),
                MofNCompleteColumn(),
                TextColumn(
                    f"{self.unit}, [red]{{task.fields[failed]}} "
                    f"{'failed' if self.label == 'sweep' else 'pruned/failed'}[/], "
                    "{task.fields[skipped]} done before"
                ),
                TimeElapsedColumn(),
                TextColumn("left"),
                TimeRemainingColumn(),
                console=Console(stderr=True),
            )
            self._progress.__enter__()
            self._task = self._progress.add_task(
                "sweep", total=self.total, failed=0, skipped=self.skipped
            )
        return self

    def advance(self, *, ok: bool) -> None:
        """One run finished (``ok`` False: it failed)."""
        self.done += 1
        self.failed += not ok
        if self._progress is not None:
            self._progress.update(self._task, advance=1, failed=self.failed)

    def __exit__(
        self,
        kind: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        if self._progress is not None:
            self._progress.__exit__(kind, exc, tb)
