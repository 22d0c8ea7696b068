"""Ops benchmark: what recording costs the event loop, writer throughput, status snapshot cost.

Run: ``.venv/bin/python bench/bench_ops.py`` (prints figures; no pass/fail).
"""

from __future__ import annotations

import math
import platform
import statistics
import tempfile
import time
from pathlib import Path

from rovapp.bus import Bus
from rovapp.clock import WallClock
from rovapp.messages import ArbiterDebug, FusedCommand, SensorHealth, SensorState, SonarScan, Topics
from rovapp.ops.config import RecordingConfig
from rovapp.ops.encoding import dumps
from rovapp.ops.recorder import _COMPRESSION, Recorder, _Segment
from rovapp.ops.status import status_snapshot

SCAN = SonarScan(
    1.0, (180.0, 172.0, 164.0, 156.0, 148.0), (0.65, 0.66, 0.68, math.nan, 0.77), (1.0,) * 5
)


def _median_ns(fn, repeats: int = 15, number: int = 5_000) -> float:  # type: ignore[no-untyped-def]
    samples = []
    for _ in range(repeats):
        t0 = time.perf_counter_ns()
        for _ in range(number):
            fn()
        samples.append((time.perf_counter_ns() - t0) / number)
    return statistics.median(samples)


def main() -> None:
    print(f"python {platform.python_version()} on {platform.machine()}")
    clock = WallClock()
    bus = Bus(clock)
    with tempfile.TemporaryDirectory() as tmp:
        rec = Recorder(bus, clock, RecordingConfig(buffer=1_000_000), Path(tmp), epoch_offset_s=0.0)
        ns = _median_ns(lambda: rec._offer(Topics.SONAR, SCAN))
        print(f"recorder hand-off on the event loop: {ns:.0f} ns per message")
        enc = _median_ns(lambda: dumps(SCAN))
        print(f"JSON encoding of a SonarScan (writer thread): {enc:.0f} ns")
        for name in ("zstd", "none"):
            seg = _Segment(Path(tmp) / f"bench-{name}.mcap", _COMPRESSION[name], 0)
            n = 50_000
            t0 = time.perf_counter()
            for i in range(n):
                seg.write(Topics.SONAR, i * 100_000_000, i * 100_000_000, dumps(SCAN))
            path = seg.close()
            dt = time.perf_counter() - t0
            print(
                f"writer ({name}): {n / dt:,.0f} SonarScan messages/s encoded+written, "
                f"{path.stat().st_size / n:.1f} bytes per message on disk"
            )
    health = {
        f"s{i}": (0.0, SensorHealth(0.0, f"s{i}", SensorState.OK, 10.0, 0.05)) for i in range(5)
    }
    bus.publish(
        Topics.ARBITER_DEBUG, ArbiterDebug(0.0, {"r": 1.0}, {"edge": 0.5}, FusedCommand(0.0))
    )
    ns = _median_ns(lambda: status_snapshot(bus, clock, health), number=1_000)
    print(f"status snapshot (5 sensors, {len(bus.all_stats())} topics): {ns / 1000:.1f} µs")


if __name__ == "__main__":
    main()
