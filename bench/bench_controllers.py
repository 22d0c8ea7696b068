"""Cost of one controller update (IT2 fuzzy PD per reducer, T1 fuzzy PD, PID) and of one
full control cycle (mission, five behaviours, arbiter, fusion) on fed inputs.

    .venv/bin/python bench/bench_controllers.py
"""

from __future__ import annotations

import asyncio
import math
import time

from rovapp.bus import Bus
from rovapp.clock import VirtualClock
from rovapp.config import parse_config
from rovapp.control import ControlLoop, NavigationConfig
from rovapp.fuzzy.controllers import (
    PID,
    IT2FuzzyPD,
    IT2FuzzyPDConfig,
    PIDConfig,
    T1FuzzyPD,
)
from rovapp.messages import DepthReading, HeadingReading, RangeReading, SonarScan, Topics
from rovapp.mission import MissionConfig

N = 5000


def per_update_us(controller: object) -> float:
    update = controller.update  # type: ignore[attr-defined]
    t0 = time.perf_counter()
    for k in range(N):
        update(0.3 * math.sin(0.01 * k), 0.05)
    return (time.perf_counter() - t0) / N * 1e6


async def cycle_us() -> float:
    clock = VirtualClock()
    bus = Bus(clock)
    tables = {"heading": {}, "depth": {}, "edge": {}, "cruise": {}, "contour": {}}
    loaded = parse_config({"behaviours": tables}, "<bench>")
    nav = NavigationConfig(mission=MissionConfig(acquire=False))
    loop = ControlLoop.from_config(nav, loaded.behaviours, bus=bus, clock=clock)
    await loop.prepare()
    for b in loop.behaviours:
        b.activate()
    angles = (180.0, 172.0, 164.0, 156.0, 148.0)
    ranges = tuple(0.82 / math.cos(math.radians(180 - a)) for a in angles)
    total = 0.0
    for k in range(2000):
        now = clock.now()
        bus.publish(Topics.HEADING, HeadingReading(now, 90.0 + math.sin(k / 9), "b"))
        bus.publish(Topics.DEPTH, DepthReading(now, 0.4 + 0.01 * math.sin(k / 7), 0, 20, "b"))
        bus.publish(Topics.PING1D, RangeReading(now, 0.65 + 0.01 * math.sin(k / 5), 1.0))
        if k % 5 == 0:
            bus.publish(Topics.SONAR, SonarScan(now, angles, ranges, (1.0,) * 5))
        t0 = time.perf_counter()
        loop.cycle(now)
        total += time.perf_counter() - t0
        await clock.advance(0.05)
    return total / 2000 * 1e6


def main() -> None:
    for reducer in ("wu_mendel", "km", "nie_tan"):
        us = per_update_us(IT2FuzzyPD(IT2FuzzyPDConfig(reducer=reducer)))
        print(f"IT2FuzzyPD[{reducer}] update: {us:.1f} us")
    print(f"T1FuzzyPD update: {per_update_us(T1FuzzyPD()):.1f} us")
    print(f"PID update: {per_update_us(PID(PIDConfig(kp=1, ki=0.1, kd=0.1))):.2f} us")
    print(f"control cycle (mission + 5 behaviours + arbiter): {asyncio.run(cycle_us()):.0f} us")


if __name__ == "__main__":
    main()
