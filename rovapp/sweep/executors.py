"""Where the cells run: this process, a local process pool, or a Dask distributed cluster.

Every executor runs :func:`~rovapp.sweep.runner.run_cell` on :class:`CellTask` s and yields the
results as they complete; none has a scheduler or protocol of its own: the pool is the standard
library's, the cluster Dask's (see docs/sweeps.md for why Dask and not Ray).
"""

from __future__ import annotations

import multiprocessing
import threading
from collections.abc import Iterator, Sequence
from concurrent.futures import Future, ProcessPoolExecutor, as_completed
from typing import Any, Protocol

from rovapp.errors import UsageError
from rovapp.sweep.runner import CellResult, CellTask, run_cell

__all__ = ["DaskExecutor", "Executor", "PoolExecutor", "SerialExecutor", "make_executor"]


class Executor(Protocol):
    """Runs cells, yielding each result as it completes (in any order)."""

    #: How many cells run at once.
    width: int

    def run(self, tasks: Sequence[CellTask]) -> Iterator[CellResult]:
        """Run ``tasks``; one result per task, failures included."""
        ...

    def close(self) -> None:
        """Release the workers (or the connection)."""
        ...


def _lost(task: CellTask, exc: BaseException) -> CellResult:
    # the worker process died (killed, out of memory): the cell failed, the sweep goes on
    return CellResult(task.cell_id, task.params, "failed", error=f"{type(exc).__name__}: {exc}")


class SerialExecutor:
    """One cell after another in this process (``--jobs 1``)."""

    width = 1

    def run(self, tasks: Sequence[CellTask]) -> Iterator[CellResult]:
        """Run ``tasks`` in order."""
        for task in tasks:
            yield run_cell(task)

    def close(self) -> None:
        """Nothing to release."""


class PoolExecutor:
    """A pool of ``jobs`` worker processes on this machine (the standard library's).

    Workers are *spawned*, not forked: the parent may hold threads (the progress bar) and an
    event loop, neither of which survives a fork safely.
    """

    def __init__(self, jobs: int) -> None:
        self.width = jobs
        self._pool: ProcessPoolExecutor | None = None
        self._lock = threading.Lock()  # rovapp tune's trial threads share the pool

    def run(self, tasks: Sequence[CellTask]) -> Iterator[CellResult]:
        """Run ``tasks`` on the pool (started on first use)."""
        with self._lock:
            if self._pool is None:
                context = multiprocessing.get_context("spawn")
                self._pool = ProcessPoolExecutor(max_workers=self.width, mp_context=context)
            pool = self._pool
        futures: dict[Future[CellResult], CellTask] = {pool.submit(run_cell, t): t for t in tasks}
        try:
            for future in as_completed(futures):
                try:
                    yield future.result()
                except Exception as exc:
                    yield _lost(futures[future], exc)
        finally:
            for future in futures:
                future.cancel()

    def close(self) -> None:
        """Stop the workers (cells not started are cancelled)."""
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None


class DaskExecutor:
    """A running Dask distributed scheduler at ``address`` (``tcp://host:8786``).

    The workers must have the same rovapp installed (and its plugins, for variants that use
    them); each task carries the cell's whole config, so they need no files.
    """

    def __init__(self, address: str, *, timeout_s: float = 30.0) -> None:
        self.address = address
        self._timeout_s = timeout_s
        self._client: Any = None
        self.width = 0

    def connect(self) -> Any:
        """The client, connected on first use; its width is the cluster's worker threads.

        Raises:
            UsageError: Dask is not installed, or no scheduler answers at the address.
        """
        if self._client is None:
            try:
                from distributed import Client
            except ModuleNotFoundError:
                raise UsageError(
                    "--cluster needs Dask distributed: pip install 'rovapp[sweep]'"
                ) from None
            try:
                self._client = Client(self.address, timeout=self._timeout_s)  # type: ignore[no-untyped-call]
            except (OSError, TimeoutError) as exc:
                raise UsageError(
                    f"--cluster {self.address}: no Dask scheduler answered ({exc})"
                ) from None
            self.width = max(1, sum(self._client.nthreads().values()))
        return self._client

    def run(self, tasks: Sequence[CellTask]) -> Iterator[CellResult]:
        """Submit every task to the cluster; yield results as workers finish them."""
        from distributed import as_completed as dask_completed

        client = self.connect()
        futures = client.map(run_cell, list(tasks), pure=False)
        by_key = {f.key: t for f, t in zip(futures, tasks, strict=True)}
        try:
            for future in dask_completed(futures):  # type: ignore[no-untyped-call]
                try:
                    yield future.result()
                except Exception as exc:
                    yield _lost(by_key[future.key], exc)
        finally:
            client.cancel(futures)

    def close(self) -> None:
        """Disconnect (the cluster itself keeps running)."""
        if self._client is not None:
            self._client.close()
            self._client = None


def make_executor(jobs: int | None, cluster: str | None) -> Executor:
    """``--cluster`` wins; else ``--jobs`` (None: every core of this machine)."""
    if cluster is not None:
        executor = DaskExecutor(cluster)
        executor.connect()  # fail now, with one clear error, before any cell
        return executor
    n = jobs if jobs is not None else (multiprocessing.cpu_count() or 1)
    if n < 1:
        raise UsageError(f"--jobs must be >= 1, got {n}")
    return SerialExecutor() if n == 1 else PoolExecutor(n)
