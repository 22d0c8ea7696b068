"""What the app's hot calls cost live (``rovapp run`` against ``rovapp sim``), per call.

A profiler samples the whole process; this times a few chosen methods with ``perf_counter``
while the app runs at its nominal rates, so each figure is what one call costs *in place*:
with the caches as the rest of the process and the idle cores leave them. Compare with the
same calls in a warm loop (``rovapp bench --only controllers``) to see the cold-path factor.

    python bench/live_call_costs.py [--seconds 20]

Prints calls per second, µs per call and ms of CPU per second for each method, and the
process's CPU share over the same window. The wrappers add about 1 µs a call. With
``--by-task`` it times every event-loop callback instead, labelled by the task it steps: where
the process's CPU goes live, task by task (what is left is the loop's own select and I/O).
Either way the garbage collector's passes are timed too, by generation.
"""

from __future__ import annotations

import argparse
import asyncio
import collections
import gc
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

_TOTALS: dict[str, list[float]] = collections.defaultdict(lambda: [0.0, 0.0])


def _timed(owner: Any, name: str, label: str) -> None:
    inner: Callable[..., Any] = getattr(owner, name)

    def wrapper(*args: Any, **kwargs: Any) -> Any:
        t0 = time.perf_counter()
        try:
            return inner(*args, **kwargs)
        finally:
            entry = _TOTALS[label]
            entry[0] += 1
            entry[1] += time.perf_counter() - t0

    setattr(owner, name, wrapper)


def _instrument() -> None:
    from asyncio import selector_events  # noqa: PLC0415

    from rovapp import ping_protocol  # noqa: PLC0415
    from rovapp.arbiter import Arbiter  # noqa: PLC0415
    from rovapp.control import ControlLoop  # noqa: PLC0415
    from rovapp.mission import Mission  # noqa: PLC0415
    from rovapp.safety.supervisor import SafetySupervisor  # noqa: PLC0415
    from rovapp.sensors import ping360  # noqa: PLC0415
    from rovapp.vehicle.link import VehicleLink  # noqa: PLC0415
    from rovapp.vehicle.session import MavlinkSession  # noqa: PLC0415

    for owner, name in (
        (ControlLoop, "cycle"),
        (Mission, "step"),
        (Arbiter, "evaluate"),
        (Arbiter, "fuse"),
        (SafetySupervisor, "check"),
        (MavlinkSession, "receive"),
        (MavlinkSession, "rc_override"),
        (VehicleLink, "_dispatch"),
        (ping_protocol.PingFrameParser, "feed"),
        (ping360.Ping360Driver, "_evaluate"),
        # every datagram the app sends (RC overrides, Ping requests, heartbeats)
        (selector_events._SelectorDatagramTransport, "sendto"),  # type: ignore[attr-defined]
    ):
        _timed(owner, name, f"{owner.__name__}.{name}")


def _label_of(callback: Any) -> str:
    task = getattr(callback, "__self__", None)
    if isinstance(task, asyncio.Task):
        return f"task {task.get_name()}"
    owner = getattr(callback, "__qualname__", None) or type(callback).__name__
    return f"callback {owner}"


def _instrument_tasks() -> None:
    """Time every event-loop callback, labelled by the task it steps (or its own name)."""
    run = asyncio.events.Handle._run

    def timed_run(handle: asyncio.Handle) -> None:
        t0 = time.perf_counter()
        try:
            run(handle)
        finally:
            entry = _TOTALS[_label_of(handle._callback)]  # type: ignore[attr-defined]
            entry[0] += 1
            entry[1] += time.perf_counter() - t0

    asyncio.events.Handle._run = timed_run  # type: ignore[method-assign]


def _instrument_gc() -> None:
    """Time the garbage collector's passes, by generation."""
    started: list[float] = []

    def callback(phase: str, info: dict[str, int]) -> None:
        if phase == "start":
            started.append(time.perf_counter())
        elif started:
            entry = _TOTALS[f"gc generation {info['generation']}"]
            entry[0] += 1
            entry[1] += time.perf_counter() - started.pop()

    gc.callbacks.append(callback)


def _report(warmup_s: float, seconds: float) -> None:
    time.sleep(warmup_s)
    for entry in _TOTALS.values():
        entry[0] = entry[1] = 0.0
    c0, t0 = time.process_time(), time.monotonic()
    time.sleep(seconds)
    c1, t1 = time.process_time(), time.monotonic()
    totals = {label: tuple(entry) for label, entry in list(_TOTALS.items())}
    wall = t1 - t0
    lines = [f"CPU share of rovapp run: {(c1 - c0) / wall:.4f} of one core over {wall:.1f} s"]
    for label, (n, total) in sorted(totals.items(), key=lambda kv: -kv[1][1]):
        lines.append(
            f"{label:40s} {n / wall:7.1f} /s {1e6 * total / max(n, 1):8.1f} us/call "
            f"{1e3 * total / wall:6.2f} ms/s"
        )
    timed = sum(total for _, total in totals.values())
    lines.append(f"{'sum of the above':40s} {'':20s} {1e3 * timed / wall:6.2f} ms/s")
    print("\n".join(lines), file=sys.stderr, flush=True)
    os.kill(os.getpid(), signal.SIGTERM)  # rovapp run stops as under systemd


def main() -> int:
    """Start ``rovapp sim``, run the instrumented app in this process, print the figures."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seconds", type=float, default=20.0, help="measuring window")
    parser.add_argument("--warmup", type=float, default=8.0, help="start-up and arming first")
    parser.add_argument("--config", type=Path, default=Path("config.toml"))
    parser.add_argument(
        "--by-task",
        action="store_true",
        help="time every event-loop callback by task instead of the chosen methods",
    )
    args = parser.parse_args()
    from rovapp.bench.stack import bench_config, rovapp_argv  # noqa: PLC0415
    from rovapp.cli import main as rovapp_main  # noqa: PLC0415

    with tempfile.TemporaryDirectory(prefix="rovapp-costs-") as tmp:
        config = bench_config(args.config, Path(tmp))
        sim = subprocess.Popen(
            rovapp_argv("sim", "--config", str(config)), stderr=subprocess.DEVNULL
        )
        try:
            time.sleep(2.0)  # the simulator's ports are open
            _instrument_tasks() if args.by_task else _instrument()
            _instrument_gc()
            reporter = threading.Thread(
                target=_report, args=(args.warmup, args.seconds), name="costs.report"
            )
            reporter.start()
            status = rovapp_main(["run", "--config", str(config)])
            reporter.join()
        finally:
            sim.terminate()
            sim.wait()
    return int(status or 0)


if __name__ == "__main__":
    raise SystemExit(main())
