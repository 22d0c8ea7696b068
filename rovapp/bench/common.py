"""Timing helpers and the machine description shared by every benchmark module."""

from __future__ import annotations

import math
import os
import platform
import statistics
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

__all__ = [
    "best_of",
    "finite_json",
    "machine_description",
    "median_ns",
    "percentile",
    "skipped",
]


def best_of(fn: Callable[[], object], repeat: int = 7, number: int = 1) -> float:
    """Best wall time of ``number`` calls, over ``repeat`` runs, per call (seconds).

    The minimum is the figure least disturbed by other work on a shared machine.
    """
    times = []
    for _ in range(max(1, repeat)):
        t0 = time.perf_counter()
        for _ in range(number):
            fn()
        times.append((time.perf_counter() - t0) / number)
    return min(times)


def median_ns(fn: Callable[[], object], repeats: int = 21, number: int = 20_000) -> float:
    """Median over ``repeats`` runs of the mean cost of ``number`` calls (nanoseconds)."""
    samples = []
    for _ in range(max(1, repeats)):
        t0 = time.perf_counter_ns()
        for _ in range(number):
            fn()
        samples.append((time.perf_counter_ns() - t0) / number)
    return statistics.median(samples)


def percentile(values: Sequence[float], q: float) -> float:
    """The ``q`` quantile (0..1) of ``values`` by the nearest-rank rule; NaN when empty."""
    if not values:
        return float("nan")
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(q * len(ordered)))]


def finite_json(node: Any) -> Any:
    """``node`` with every non-finite float replaced by ``None`` (strict JSON has no NaN)."""
    if isinstance(node, dict):
        return {k: finite_json(v) for k, v in node.items()}
    if isinstance(node, (list, tuple)):
        return [finite_json(v) for v in node]
    if isinstance(node, float) and not math.isfinite(node):
        return None
    return node


def skipped(reason: str) -> dict[str, Any]:
    """The result of a section that could not run here (an optional dependency is missing)."""
    return {"skipped": reason}


def _cpu_model() -> str:
    # platform.processor() is empty on most Linux builds; /proc/cpuinfo names the part.
    try:
        text = Path("/proc/cpuinfo").read_text(encoding="utf-8", errors="replace")
    except OSError:
        return platform.processor() or platform.machine()
    for line in text.splitlines():
        key, _, value = line.partition(":")
        if key.strip() in ("model name", "Model", "Hardware", "cpu model"):
            return value.strip()
    return platform.processor() or platform.machine()


def machine_description() -> dict[str, Any]:
    """What produced the figures: CPU, cores, OS, Python, numpy and the load at the start."""
    import numpy as np  # noqa: PLC0415 - keep `rovapp bench --help` light

    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else None
    return {
        "cpu": _cpu_model(),
        "machine": platform.machine(),
        "cpus": os.cpu_count(),
        "system": f"{platform.system()} {platform.release()}",
        "python": f"{platform.python_implementation()} {platform.python_version()}",
        "numpy": np.__version__,
        "load_average_1min": load,
    }
