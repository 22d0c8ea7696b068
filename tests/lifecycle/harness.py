"""Operator scenarios in lockstep: the app in ``start = "operator"`` beside a script task.

The script runs on the app's virtual clock while :func:`run_lockstep` advances it, so commands
that wait for ACKs and HEARTBEATs complete in simulated time. ``Scenario.at(t)`` sleeps to a
simulated time; ``Scenario.command`` submits as the operator would (via the lifecycle's
command service, as the status socket and the console do).
"""

from __future__ import annotations

import asyncio
import tomllib
from collections.abc import Awaitable, Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rovapp.config import parse_config
from rovapp.demo import variants
from rovapp.demo.lockstep import DemoResult, run_lockstep
from rovapp.lifecycle.controller import LifecycleController
from rovapp.messages import CommandAnswer
from rovapp.sim.pilot import ScriptedPilot

ROOT = Path(__file__).resolve().parents[2]


def shipped() -> dict[str, Any]:
    return tomllib.loads((ROOT / "config.toml").read_text(encoding="utf-8"))


@dataclass
class Sample:
    t: float
    armed: bool
    mode: int
    channels: tuple[int, ...]
    overrides: int  # RC override frames the autopilot obeyed so far
    state: str
    phase: str


@dataclass
class Scenario:
    app: Any = None
    runner: Any = None
    samples: list[Sample] = field(default_factory=list)
    ready: asyncio.Event = field(default_factory=asyncio.Event)
    pilot: ScriptedPilot | None = None

    @property
    def lifecycle(self) -> LifecycleController:
        ctl = self.app.parts.commands
        assert isinstance(ctl, LifecycleController)
        return ctl

    @property
    def now(self) -> float:
        return float(self.app.clock.now())

    async def at(self, t: float) -> None:
        await self.app.clock.sleep_until(t)

    async def command(self, name: str) -> CommandAnswer:
        return await self.lifecycle.submit(name, "test")

    def add_pilot(self) -> ScriptedPilot:
        self.pilot = ScriptedPilot(self.app.clock, self.runner.memory_link("mavlink"))
        self.pilot.start()
        return self.pilot

    def on_step(self, now: float, runner: Any, app: Any) -> None:
        if self.app is not app:  # the first app, or a fresh one after a restart
            self.app, self.runner = app, runner
            self.ready.set()
        ap = runner.autopilot
        status = app.parts.commands
        mission = status.mission.status(now)
        self.samples.append(
            Sample(
                now,
                bool(ap.armed),
                int(ap.mode),
                tuple(ap.channels(now)),
                ap.rc_override_frames,
                status.state.value,
                mission.phase.value,
            )
        )


async def run_operator(
    script: Callable[[Scenario], Awaitable[None]],
    *,
    seed: int = 1,
    run_s: float = 60.0,
    overrides: dict[str, Any] | None = None,
    step_s: float = 0.05,
    on_step: Callable[[float, Any, Any], None] | None = None,
    restart_s: float | None = None,
) -> tuple[Scenario, DemoResult]:
    """Run the shipped config in operator mode for ``run_s`` simulated s with ``script`` beside."""
    data = shipped()
    more = variants.start_overrides(seed, data) | dict(overrides or {})
    more.setdefault("app.log_level", "warning")
    loaded = parse_config(variants.apply(data, more), "config.toml")
    sc = Scenario()
    stop = asyncio.Event()

    async def scripted() -> None:
        await sc.ready.wait()
        await script(sc)

    def step(now: float, runner: Any, app: Any) -> None:
        if on_step is not None:
            on_step(now, runner, app)
        sc.on_step(now, runner, app)

    async with asyncio.TaskGroup() as tg:
        task = tg.create_task(scripted(), name="test.script")
        result = await run_lockstep(
            loaded,
            max_sim_s=run_s,
            step_s=step_s,
            on_step=step,
            stop=stop,
            start="operator",
            keep_trace=False,
            restart_s=restart_s,
        )
        if not task.done():
            task.cancel()
    return sc, result
