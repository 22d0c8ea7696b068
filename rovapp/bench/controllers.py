"""Cost of the control path: one controller update, one arbiter evaluation, one control cycle.

The control cycle (mission, five behaviours with their controllers, arbiter, fusion) runs on
fed bus inputs and a virtual clock, so only the computation is timed.
"""

from __future__ import annotations

import asyncio
import math
import time
from typing import Any

__all__ = ["controller_figures"]

SECTOR = (180.0, 172.0, 164.0, 156.0, 148.0)


def _per_update_us(update: Any, n: int) -> float:
    t0 = time.perf_counter()
    for k in range(n):
        update(0.3 * math.sin(0.01 * k), 0.05)
    return (time.perf_counter() - t0) / n * 1e6


def _update_figures(n: int) -> dict[str, float]:
    from rovapp.fuzzy.controllers import (  # noqa: PLC0415
        PID,
        IT2FuzzyPD,
        IT2FuzzyPDConfig,
        PIDConfig,
        T1FuzzyPD,
    )

    out: dict[str, float] = {}
    for reducer in ("wu_mendel", "km", "nie_tan"):
        out[f"it2_fpd[{reducer}]"] = _per_update_us(
            IT2FuzzyPD(IT2FuzzyPDConfig(reducer=reducer)).update, n
        )
    # The numpy path the scalar Wu-Mendel path replaced (same result to the bit), for the ratio.
    ref = IT2FuzzyPD()
    vectorised = ref._infer_vectorised

    def reference(error: float, dt: float) -> float:
        return vectorised(error, 5.0 * error * dt)

    out["it2_fpd[wu_mendel, numpy path]"] = _per_update_us(reference, max(50, n // 10))
    out["t1_fpd"] = _per_update_us(T1FuzzyPD().update, n)
    out["pid"] = _per_update_us(PID(PIDConfig(kp=1, ki=0.1, kd=0.1)).update, n)
    return out


async def _cycle_figures(cycles: int) -> dict[str, float]:
    from rovapp.bus import Bus  # noqa: PLC0415
    from rovapp.clock import VirtualClock  # noqa: PLC0415
    from rovapp.config import parse_config  # noqa: PLC0415
    from rovapp.control import ControlLoop, NavigationConfig  # noqa: PLC0415
    from rovapp.messages import (  # noqa: PLC0415
        DepthReading,
        HeadingReading,
        RangeReading,
        SonarScan,
        Topics,
    )
    from rovapp.mission import MissionConfig  # noqa: PLC0415

    clock = VirtualClock()
    bus = Bus(clock)
    tables: dict[str, Any] = {"heading": {}, "depth": {}, "edge": {}, "cruise": {}, "contour": {}}
    loaded = parse_config({"behaviours": tables}, "<bench>")
    nav = NavigationConfig(mission=MissionConfig(acquire=False))
    loop = ControlLoop.from_config(nav, loaded.behaviours, bus=bus, clock=clock)
    await loop.prepare()
    for b in loop.behaviours:
        b.activate()
    ranges = tuple(0.82 / math.cos(math.radians(180 - a)) for a in SECTOR)
    total = 0.0
    for k in range(cycles):
        now = clock.now()
        bus.publish(Topics.HEADING, HeadingReading(now, 90.0 + math.sin(k / 9), "b"))
        bus.publish(Topics.DEPTH, DepthReading(now, 0.4 + 0.01 * math.sin(k / 7), 0, 20, "b"))
        bus.publish(Topics.PING1D, RangeReading(now, 0.65 + 0.01 * math.sin(k / 5), 1.0))
        if k % 5 == 0:
            bus.publish(Topics.SONAR, SonarScan(now, SECTOR, ranges, (1.0,) * 5))
        t0 = time.perf_counter()
        loop.cycle(now)
        total += time.perf_counter() - t0
        await clock.advance(0.05)
    errors: dict[str, float | None] = {b.name: 0.1 for b in loop.behaviours}
    evaluate = loop.arbiter.evaluate
    t0 = time.perf_counter()
    for k in range(cycles):
        errors["heading"] = 0.3 * math.sin(k / 9)
        evaluate(errors)
    arbiter = (time.perf_counter() - t0) / cycles
    return {"control_cycle_us": total / cycles * 1e6, "arbiter_evaluate_us": arbiter * 1e6}


def controller_figures(quick: bool = False) -> dict[str, Any]:
    """µs per controller update (each kind and reducer), arbiter evaluation and control cycle.

    Args:
        quick: fewer iterations (a smoke run).
    """
    updates = _update_figures(200 if quick else 5000)
    cycle = asyncio.run(_cycle_figures(50 if quick else 2000))
    return {"update_us": updates, **cycle}
