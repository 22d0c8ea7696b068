"""The fault injector itself, on what the simulator does (one short lockstep run)."""

from __future__ import annotations

import math
from typing import Any

from rovapp.config import parse_config
from rovapp.demo import variants
from rovapp.demo.lockstep import run_lockstep
from rovapp.messages import Topics
from rovapp.sim.faults import Fault, FaultInjector


async def test_dead_thruster_and_muted_device_act_on_the_sim_side(
    shipped_config: dict[str, Any],
) -> None:
    data = shipped_config
    loaded = parse_config(variants.apply(data, variants.start_overrides(2, data)), "config.toml")
    injector = FaultInjector(
        [Fault("dead_thruster", "thruster3", 15.0), Fault("mute", "ping1d", 18.0, 1.0)], seed=1
    )
    pwm: list[tuple[float, tuple[float, ...]]] = []

    def on_step(now: float, runner: Any, app: Any) -> None:
        injector.step(now, runner, app)
        pwm.append((now, tuple(runner.sim.motor_pwm)))

    await run_lockstep(loaded, max_sim_s=22.0, step_s=0.1, on_step=on_step)
    before = [p for t, p in pwm if 5.0 <= t < 15.0]
    after = [p for t, p in pwm if t >= 15.2]
    assert any(p[2] != 1500.0 for p in before)  # thruster 3 was working
    assert all(p[2] == 1500.0 for p in after)  # then held at neutral ...
    assert any(p[0] != 1500.0 for p in after)  # ... while the others still drive
    assert injector.dropped.get("ping1d", 0) > 0


async def test_push_drives_the_vehicle_into_the_sonar_blind_zone(
    shipped_config: dict[str, Any],
) -> None:
    """The push reaches the wall; inside the 0.3 m blanking the sonar reads a phantom range."""
    data = shipped_config
    loaded = parse_config(variants.apply(data, variants.start_overrides(2, data)), "config.toml")
    injector = FaultInjector([Fault("push", "port", 20.0)], seed=1)
    seen: list[tuple[float, float, float]] = []  # time, true wall distance, closest sonar range

    def on_step(now: float, runner: Any, app: Any) -> None:
        injector.step(now, runner, app)
        scan = app.bus.last(Topics.SONAR)
        if scan is not None and now >= 20.0:
            finite = [r for r in scan.ranges_m if math.isfinite(r)]
            seen.append((now, runner.sim.truth().wall_distance_m, min(finite, default=math.nan)))

    await run_lockstep(loaded, max_sim_s=40.0, step_s=0.1, on_step=on_step)
    blind = [(w, r) for t, w, r in seen if w < 0.25]
    assert len(blind) > 20  # pushed well inside the blanking range for seconds
    assert all(not r < 0.3 for _, r in blind)  # ... and the sonar never reads it that close
