"""The fault injector itself, on what the simulator does (one short lockstep run)."""

from __future__ import annotations

import math
from typing import Any

from rovapp.config import parse_config
from rovapp.demo import variants
from rovapp.demo.lockstep import run_lockstep
from rovapp.messages import Topics
from rovapp.safety.supervisor import SafetySupervisor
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
    """The push reaches the wall; inside the 0.3 m blanking the sonar reads a phantom range.

    What the shipped wall check relies on: the phantom (the wall-vehicle-wall echo) on the
    perpendicular beams sometimes rises above ``min_wall_distance_m`` — a plain threshold would
    end the close episode there — but stays below the clear level (``wall_clear_margin_m``
    past it), so the episode and its hold go on; and the shipped policy does report it.
    """
    data = shipped_config
    loaded = parse_config(variants.apply(data, variants.start_overrides(2, data)), "config.toml")
    safety = loaded.root.safety
    injector = FaultInjector([Fault("push", "port", 20.0)], seed=1)
    seen: list[tuple[float, float, float]] = []  # time, true wall distance, side-beam range

    def on_step(now: float, runner: Any, app: Any) -> None:
        injector.step(now, runner, app)
        scan = app.bus.last(Topics.SONAR)
        if scan is not None and now >= 20.0:
            side = [
                r
                for a, r in zip(scan.angles_deg, scan.ranges_m, strict=True)
                if abs(a - 180.0) <= safety.wall_beam_tolerance_deg and math.isfinite(r)
            ]
            seen.append((now, runner.sim.truth().wall_distance_m, min(side, default=math.nan)))

    result = await run_lockstep(loaded, max_sim_s=40.0, step_s=0.1, on_step=on_step)
    blind = [r for _, w, r in seen if w < 0.25]
    assert len(blind) > 20  # pushed well inside the blanking range for seconds
    assert all(not r < 0.3 for r in blind)  # ... and the sonar never reads it that close
    assert any(r >= safety.min_wall_distance_m for r in blind)  # a phantom past the threshold
    assert all(r < safety.min_wall_distance_m + safety.wall_clear_margin_m for r in blind)
    supervisor = next(s for s in result.app.parts.control if isinstance(s, SafetySupervisor))
    assert "wall_too_close" in {e.fault for e in supervisor.events if e.active}
