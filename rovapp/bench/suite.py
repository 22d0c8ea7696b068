"""Run every benchmark section in one process and check the results against the targets."""

from __future__ import annotations

import time
import traceback
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from rovapp.bench.common import machine_description

__all__ = ["PI3_SLOWDOWN", "SECTIONS", "TARGETS", "run_suite", "targets"]

#: A Raspberry Pi 3 is roughly 8-10x slower per core than the reference machine (issue 9).
PI3_SLOWDOWN = 9.0

#: Section names in run order.
SECTIONS = (
    "classifier",
    "reducers",
    "controllers",
    "simulator",
    "wake",
    "latency",
    "processes",
)


def _runners(config: Path, quick: bool) -> dict[str, Callable[[], dict[str, Any]]]:
    from rovapp.bench import classifier, controllers, live, simulator, wake  # noqa: PLC0415

    live_s = 2.0 if quick else 30.0
    return {
        "classifier": lambda: classifier.classifier_figures(quick),
        "reducers": lambda: classifier.reducer_figures(quick),
        "controllers": lambda: controllers.controller_figures(quick),
        "simulator": lambda: simulator.simulator_figures(config, quick),
        # What an idle pause costs the next instructions: read the CPU shares below with it.
        "wake": lambda: wake.wake_penalty(quick),
        # 60 s: ~2,000 readings, so the p99 rests on ~20 samples rather than 7.
        "latency": lambda: live.latency_figures(config, 2 * live_s, 0.5 if quick else 2.0),
        "processes": lambda: live.process_figures(config, live_s),
    }


def run_suite(
    config: Path,
    *,
    quick: bool = False,
    only: Sequence[str] | None = None,
    progress: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """Measure every section (or ``only`` those) and return one JSON-able result.

    A section that fails records its error instead of aborting the rest, so one missing
    optional dependency or busy port does not cost the other figures.

    Args:
        config: the config file the live sections and the demo figure run.
        quick: tiny budgets everywhere (a smoke run; the figures are not meaningful).
        only: section names to run (default: all of :data:`SECTIONS`).
        progress: called with each section name before it runs.
    """
    runners = _runners(config, quick)
    chosen = [s for s in SECTIONS if only is None or s in only]
    sections: dict[str, Any] = {}
    wall: dict[str, float] = {}
    for name in chosen:
        if progress is not None:
            progress(name)
        t0 = time.perf_counter()
        try:
            sections[name] = runners[name]()
        except Exception as exc:  # report it, keep the other sections
            sections[name] = {"error": f"{type(exc).__name__}: {exc}"}
            sections[name]["traceback"] = traceback.format_exc(limit=3)
        wall[name] = time.perf_counter() - t0
    return {
        "machine": machine_description(),
        "quick": quick,
        "config": str(config),
        "sections": sections,
        "section_wall_s": wall,
        "targets": targets(sections),
    }


def _get(data: dict[str, Any], *path: str) -> Any:
    node: Any = data
    for key in path:
        if not isinstance(node, dict) or key not in node:
            return None
        node = node[key]
    return node


#: (name, section path, comparison, target, unit, scales on a Pi 3 as: "cpu" | "speed" | None)
TARGETS: tuple[tuple[str, tuple[str, ...], str, float, str, str | None], ...] = (
    ("end-to-end latency p99", ("latency", "latency", "total", "p99_ms"), "<=", 2.0, "ms", None),
    (
        "whole app CPU share, idle machine",
        ("processes", "run_cpu_share_of_one_core"),
        "<=",
        0.05,
        "core",
        "cpu",
    ),
    (
        "whole app CPU share, cores kept busy (as next to video streaming)",
        ("processes", "run_cpu_share_of_one_core_busy_machine"),
        "<=",
        0.05,
        "core",
        "cpu",
    ),
    (
        "peak RSS of rovapp run",
        ("processes", "peak_rss_mb", "rovapp run"),
        "<=",
        120.0,
        "MiB",
        None,
    ),
    ("start-up to READY", ("processes", "startup_to_ready_s"), "<=", 3.0, "s", None),
    ("demo in lockstep", ("simulator", "with_app", "rtf_wall"), ">=", 50.0, "x real time", "speed"),
)


def targets(sections: dict[str, Any]) -> list[dict[str, Any]]:
    """Each target of issue 9 with the measured value, whether it is met, and a Pi 3 estimate.

    The Pi 3 estimate scales CPU-bound figures by :data:`PI3_SLOWDOWN` (CPU share up, speed
    down); latency, memory and start-up are not scaled (they are dominated by the loop periods,
    the interpreter's footprint and the autopilot's arming respectively on this machine).
    """
    out = []
    for name, path, op, target, unit, scaling in TARGETS:
        value = _get(sections, *path)
        if not isinstance(value, (int, float)):
            out.append({"name": name, "target": f"{op} {target:g} {unit}", "value": None})
            continue
        met = value <= target if op == "<=" else value >= target
        pi3: float | None = None
        if scaling == "cpu":
            pi3 = value * PI3_SLOWDOWN
        elif scaling == "speed":
            pi3 = value / PI3_SLOWDOWN
        row: dict[str, Any] = {
            "name": name,
            "target": f"{op} {target:g} {unit}",
            "value": float(value),
            "unit": unit,
            "met": met,
        }
        if pi3 is not None:
            row["pi3_estimate"] = pi3
            row["pi3_met"] = pi3 <= target if op == "<=" else pi3 >= target
        out.append(row)
    return out
