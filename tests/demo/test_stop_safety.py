"""SIGTERM or a killed link mid-mission: the thrusters end neutral, on what the sim received."""

from __future__ import annotations

import asyncio
from dataclasses import dataclass, field
from typing import Any

from rovapp.app import App
from rovapp.config import parse_config
from rovapp.demo import variants
from rovapp.demo.lockstep import run_lockstep
from rovapp.sim.runner import SimRunner

NEUTRAL = 1500
STEP = 0.02
#: Channels the output stage drives: throttle 3, yaw 4, forward 5, lateral 6.
DRIVEN = (2, 3, 4, 5)


@dataclass
class Recorder:
    """Samples what the simulated autopilot sees every ``STEP`` of virtual time."""

    fault_at: float
    on_fault: Any
    samples: list[tuple[float, list[int], bool, tuple[float, ...]]] = field(default_factory=list)
    fired: bool = False

    def __call__(self, now: float, runner: SimRunner, app: App) -> None:
        if not self.fired and now >= self.fault_at:
            self.fired = True
            self.on_fault(runner, app)
        channels = runner.autopilot.channels(now)
        self.samples.append((now, channels, runner.autopilot.armed, runner.sim.motor_pwm))

    def first(self, predicate: Any) -> float:
        for t, ch, armed, motors in self.samples:
            if t >= self.fault_at and predicate(ch, armed, motors):
                return t - self.fault_at
        raise AssertionError("never happened")


def _loaded(data: dict[str, Any], overrides: dict[str, Any] | None = None) -> Any:
    more = variants.start_overrides(2, data) | (overrides or {})
    return parse_config(variants.apply(data, more), "config.toml")


def _moving(samples: list[tuple[float, list[int], bool, tuple[float, ...]]], t0: float) -> bool:
    # Before the fault the mission was really under way: sticks off neutral, motors running.
    before = [s for s in samples if t0 - 5.0 <= s[0] < t0]
    return any(any(s[1][i] != NEUTRAL for i in DRIVEN) for s in before)


async def test_sigterm_mid_mission_neutral_within_half_a_second(
    shipped_config: dict[str, Any],
) -> None:
    stop = asyncio.Event()
    rec = Recorder(fault_at=60.0, on_fault=lambda runner, app: stop.set())
    result = await run_lockstep(
        _loaded(shipped_config), max_sim_s=120.0, step_s=STEP, on_step=rec, stop=stop
    )
    assert result.exit_status == 0
    assert _moving(rec.samples, rec.fault_at)
    sticks = rec.first(lambda ch, armed, motors: all(ch[i] == NEUTRAL for i in DRIVEN))
    thrusters = rec.first(lambda ch, armed, motors: not armed and set(motors) == {1500.0})
    assert sticks <= 0.5
    assert thrusters <= 0.5
    assert not result.runner.autopilot.armed


async def test_link_killed_mid_mission_autopilot_neutral_within_half_a_second(
    shipped_config: dict[str, Any],
) -> None:
    # Both directions cut: nothing we send arrives any more, so only the autopilot can act.
    # With RC_OVERRIDE_TIME = 0.5 s (the vehicle setting docs/deploy.md asks for; ArduSub's
    # default is 3 s) the overrides expire and ArduSub falls back to neutral sticks.
    def kill(runner: SimRunner, app: App) -> None:
        for pair in runner._pairs:  # the in-memory "cable": close both ends
            pair.app.close()
            pair.sim.close()

    rec = Recorder(fault_at=60.0, on_fault=kill)
    overrides = {"sim.endpoints.autopilot.rc_override_time": 0.5}
    result = await run_lockstep(
        _loaded(shipped_config, overrides), max_sim_s=90.0, step_s=STEP, on_step=rec
    )
    assert _moving(rec.samples, rec.fault_at)
    sticks = rec.first(lambda ch, armed, motors: all(ch[i] == NEUTRAL for i in DRIVEN))
    assert sticks <= 0.5 + STEP
    assert result.exit_status == 1  # the app saw its link die: a runtime failure, not a success
