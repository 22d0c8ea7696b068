"""The fault injector itself, on what the simulator does (one short lockstep run)."""

from __future__ import annotations

from typing import Any

from rovapp.config import parse_config
from rovapp.demo import variants
from rovapp.demo.lockstep import run_lockstep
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
