"""One cell, one lockstep demo run: the function every executor calls, in any process.

A :class:`CellTask` is plain data (the cell's whole config as a dict), so an executor ships it
by pickling and the worker needs nothing but rovapp installed: no config file, no shared disk.
The run is deterministic for its config: the same task gives the same summary (but its
wall-clock figures) and the same trace digest on any worker.
"""

from __future__ import annotations

import hashlib
import os
import socket
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Literal

from rovapp import __version__
from rovapp.config import parse_config
from rovapp.demo.lockstep import run_in_lockstep_loop, run_lockstep
from rovapp.logs import configure_logging

__all__ = ["CellResult", "CellTask", "run_cell", "trace_digest"]


@dataclass(frozen=True)
class CellTask:
    """Everything a worker needs for one run."""

    cell_id: str
    params: Mapping[str, Any]
    data: Mapping[str, Any]
    max_sim_s: float
    log_level: str = "error"
    #: The sweep's rovapp version; a worker with another refuses the run.
    version: str = ""
    #: Named in a config error (the cell's config is built from this file).
    source: str = "<sweep cell>"


@dataclass(frozen=True)
class CellResult:
    """What came back: a summary, or the error that ended the run."""

    cell_id: str
    params: Mapping[str, Any]
    status: Literal["ok", "failed"]
    summary: Mapping[str, Any] | None = None
    error: str | None = None
    #: SHA-256 of the run's trace (every sample and classification, exact float reprs).
    trace_sha256: str | None = None
    #: Where it ran (host:pid): for the record, not part of the result's value.
    worker: str = field(default="", compare=False)


def trace_digest(trace: Any) -> str:
    """SHA-256 of a :class:`~rovapp.demo.trace.Trace`: equal digests, bit-equal traces."""
    text = repr((trace.samples, trace.classifications, trace.angles_deg))
    return hashlib.sha256(text.encode()).hexdigest()


def run_cell(task: CellTask) -> CellResult:
    """Run one cell; any error is caught and returned, so one bad cell never ends a sweep."""
    worker = f"{socket.gethostname()}:{os.getpid()}"
    if task.version and task.version != __version__:
        return CellResult(
            task.cell_id,
            task.params,
            "failed",
            error=f"worker has rovapp {__version__}, the sweep {task.version}",
            worker=worker,
        )
    try:
        _configure_logging(task.log_level)
        summary, digest = _run(task)
    except Exception as exc:  # a cell's failure is data: recorded, and the sweep goes on
        return CellResult(task.cell_id, task.params, "failed", error=_describe(exc), worker=worker)
    return CellResult(task.cell_id, task.params, "ok", summary, None, digest, worker)


def _run(task: CellTask) -> tuple[dict[str, Any], str]:
    loaded = parse_config(dict(task.data), task.source)
    result = run_in_lockstep_loop(run_lockstep(loaded, max_sim_s=task.max_sim_s))
    return result.summary, trace_digest(result.trace)


def _configure_logging(level: str) -> None:
    # every run: cheap, and a process that runs cells may have logged otherwise in between
    configure_logging(level, "json")


def _describe(exc: BaseException) -> str:
    if isinstance(exc, BaseExceptionGroup) and len(exc.exceptions) == 1:
        return _describe(exc.exceptions[0])
    return f"{type(exc).__name__}: {exc}"
