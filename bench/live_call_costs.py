"""What the app's hot calls cost live (``rovapp run`` against ``rovapp sim``), per call.

A profiler samples the whole process; this times a few chosen methods with ``perf_counter``
while the app runs at its nominal rates, so each figure is what one call costs *in place*:
with the caches as the rest of the process and the idle cores leave them. Compare with the
same calls in a warm loop (``rovapp bench --only controllers``) to see the cold-path factor.

    python bench/live_call_costs.py [--seconds 20]

Prints calls per second, µs per call and ms of CPU per second for each method, and the
process's CPU share over the same window. The wrappers add about 1 µs a call.
"""

from __future__ import annotations

import argparse
import collections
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
    ):
        _timed(owner, name, f"{owner.__name__}.{name}")


def _report(warmup_s: float, seconds: float) -> None:
    time.sleep(warmup_s)
    for entry in _TOTALS.values():
        entry[0] = entry[1] = 0.0
    c0, t0 = time.process_time(), time.monotonic()
    time.sleep(seconds)
    c1, t1 = time.process_time(), time.monotonic()
    wall = t1 - t0
    lines = [f"CPU share of rovapp run: {(c1 - c0) / wall:.4f} of one core over {wall:.1f} s"]
    for label, (n, total) in sorted(_TOTALS.items(), key=lambda kv: -kv[1][1]):
        lines.append(
            f"{label:32s} {n / wall:7.1f} /s {1e6 * total / max(n, 1):8.1f} us/call "
            f"{1e3 * total / wall:6.2f} ms/s"
        )
    print("\n".join(lines), file=sys.stderr, flush=True)
    os.kill(os.getpid(), signal.SIGTERM)  # rovapp run stops as under systemd


def main() -> int:
    """Start ``rovapp sim``, run the instrumented app in this process, print the figures."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seconds", type=float, default=20.0, help="measuring window")
    parser.add_argument("--warmup", type=float, default=8.0, help="start-up and arming first")
    parser.add_argument("--config", type=Path, default=Path("config.toml"))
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
            _instrument()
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
