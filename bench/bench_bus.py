"""Bus benchmark: median cost of one publish delivered to 4 subscribers, and message classes.

Run: ``.venv/bin/python bench/bench_bus.py`` (prints figures; no pass/fail).
Target (issue 2): ≤ 5 µs per publish to 4 subscribers on this class of machine.
"""

from __future__ import annotations

import platform
import statistics
import time
from dataclasses import dataclass

from pydantic import BaseModel, ConfigDict

from rovapp.bus import Bus, Topic
from rovapp.clock import WallClock
from rovapp.messages import RangeReading


class RangeModel(BaseModel):
    model_config = ConfigDict(frozen=True)
    stamp: float
    distance_m: float
    confidence: float
    source: str = "ping1d"


@dataclass(frozen=True, slots=True)
class RangeDC:
    stamp: float
    distance_m: float
    confidence: float
    source: str = "ping1d"


def _median_ns(fn, repeats: int = 21, number: int = 20_000) -> float:  # type: ignore[no-untyped-def]
    samples = []
    for _ in range(repeats):
        t0 = time.perf_counter_ns()
        for _ in range(number):
            fn()
        samples.append((time.perf_counter_ns() - t0) / number)
    return statistics.median(samples)


def main() -> None:
    bus = Bus(WallClock())
    topic = Topic("bench.range", RangeReading)
    subs = [bus.latest(topic, "l0"), bus.latest(topic, "l1")]
    subs += [bus.queue(topic, "q0", maxsize=64), bus.queue(topic, "q1", maxsize=64)]
    msg = RangeReading(0.0, 1.0, 0.9)
    publish_ns = _median_ns(lambda: bus.publish(topic, msg))

    # Same, with the readers draining (the realistic steady state: queues are not full).
    def publish_and_drain() -> None:
        bus.publish(topic, msg)
        for s in subs:
            s.poll()

    drain_ns = _median_ns(publish_and_drain)
    dc_ns = _median_ns(lambda: RangeDC(0.0, 1.0, 0.9))
    pd_ns = _median_ns(lambda: RangeModel(stamp=0.0, distance_m=1.0, confidence=0.9))
    machine = f"{platform.machine()} {platform.processor() or ''}".strip()
    print(f"machine: {machine}, python {platform.python_version()}")
    print(
        f"publish to 4 subscribers (2 latest, 2 queue), median: {publish_ns / 1000:.2f} µs"
        "  (target ≤ 5 µs)"
    )
    print(f"publish + 4 reads, median:                          {drain_ns / 1000:.2f} µs")
    print(f"message construction, frozen slotted dataclass:     {dc_ns / 1000:.3f} µs")
    print(
        f"message construction, frozen pydantic model:        {pd_ns / 1000:.3f} µs"
        f"  ({pd_ns / dc_ns:.1f}× the dataclass)"
    )


if __name__ == "__main__":
    main()
