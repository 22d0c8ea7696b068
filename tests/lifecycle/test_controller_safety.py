"""The lifecycle with the safety supervisor, without the simulator (room ``lifecycle``).

The supervisor wired as ``rovapp.compose`` wires it (its gate around the output stage's writer,
``engaged`` read from the lifecycle) on the fake autopilot: START's checks come from the
supervisor, a latching failsafe while driving puts the lifecycle in ``failsafe`` with its
causes, and a disarm reaction ends the run there.
"""

from __future__ import annotations

import asyncio
import math
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager

from rovapp.messages import (
    DepthReading,
    HeadingReading,
    MavlinkTelemetry,
    RangeReading,
    SonarScan,
    Topics,
)
from rovapp.safety.config import FaultRule, Reaction, ReactionsConfig, SafetyConfig
from rovapp.safety.watch import LEAK_BIT
from rovapp.testing import advance_until
from rovapp.vehicle.output import OutputMode
from tests.lifecycle.test_controller_commands import Service, service

ANGLES = (180.0, 172.0, 164.0, 156.0, 148.0)


async def _feed(s: Service, wall: list[float]) -> None:
    """Healthy, slightly moving readings every 50 ms (the supervisor's stuck check)."""
    bus, clock = s.rig.bus, s.rig.clock
    while True:
        t = clock.now()
        wobble = 0.001 * math.sin(t)
        bus.publish(Topics.PING1D, RangeReading(t, 0.65 + wobble, 0.9))
        bus.publish(Topics.SONAR, SonarScan(t, ANGLES, (wall[0] + wobble,) * 5, (1.0,) * 5, "t"))
        bus.publish(Topics.HEADING, HeadingReading(t, 90.0 + math.sin(t), "compass"))
        bus.publish(Topics.DEPTH, DepthReading(t, 1.0 + wobble, 1.1e5, 15.0, "bar30"))
        await clock.sleep(0.05)


@asynccontextmanager
async def supervised(config: SafetyConfig | None = None) -> AsyncIterator[tuple[Service, list]]:
    wall = [0.82]  # the sonar's range to the wall; a test moves it
    async with service(safety=config or SafetyConfig()) as s:
        rig, sup = s.rig, s.ctl.supervisor
        assert sup is not None
        rig.tasks.append(asyncio.create_task(_feed(s, wall), name="test.feed"))
        ready = asyncio.Event()
        rig.tasks.append(asyncio.create_task(sup.run(ready), name="test.safety"))
        await advance_until(rig.clock, ready.is_set)
        life = asyncio.Event()
        rig.tasks.append(asyncio.create_task(s.ctl.run(life), name="test.lifecycle"))
        await advance_until(rig.clock, life.is_set)
        await rig.clock.advance(1.0)
        yield s, wall


def _leak(s: Service) -> None:
    fields = {
        "onboard_control_sensors_enabled_extended": float(LEAK_BIT),
        "onboard_control_sensors_health_extended": 0.0,
    }
    s.rig.bus.publish(Topics.TELEMETRY, MavlinkTelemetry(s.rig.clock.now(), "SYS_STATUS", fields))


async def test_start_is_refused_while_the_supervisor_sees_a_fault() -> None:
    async with supervised() as (s, wall):
        wall[0] = 0.40  # closer than the wall limit: a fault only the supervisor knows
        await s.rig.clock.advance(2.0)
        answer = await s.submit("start")
        assert not answer.accepted and answer.state == "idle"
        assert answer.reasons == ("fault active: wall_too_close:wall (0.40 m (sonar 180°))",)
        assert not s.rig.fake.armed
        wall[0] = 0.82
        await s.rig.clock.advance(3.0)
        answer = await s.submit("start")
        assert answer.accepted, answer.reasons
        assert s.ctl.supervisor is not None and s.ctl.supervisor.engaged()


async def test_resume_after_the_pilot_is_refused_while_the_supervisor_sees_a_fault() -> None:
    async with supervised() as (s, wall):
        assert (await s.submit("start")).accepted
        assert (await s.submit("pilot")).accepted
        wall[0] = 0.40
        await s.rig.clock.advance(2.0)
        answer = await s.submit("resume")
        assert not answer.accepted and answer.state == "pilot"
        assert answer.reasons == ("fault active: wall_too_close:wall (0.40 m (sonar 180°))",)


async def test_a_latching_failsafe_while_driving_is_the_failsafe_state_with_its_cause() -> None:
    async with supervised() as (s, _):
        assert (await s.submit("start")).accepted
        await s.rig.clock.advance(0.5)
        _leak(s)
        await advance_until(s.rig.clock, lambda: s.ctl.state.value != "running")
        assert s.ctl.state.value == "failsafe"
        assert s.ctl.reason == "failsafe surface: leak:autopilot"
        assert s.output.mode is OutputMode.DRIVE  # surfacing with the behaviours
        assert s.mission.aborted
        answer = await s.submit("start")
        assert not answer.accepted
        assert answer.reasons[0].endswith("; failsafe surface: leak:autopilot; STOP clears it")


async def test_a_disarm_failsafe_ends_the_run_in_the_failsafe_state() -> None:
    config = SafetyConfig(reactions=ReactionsConfig(leak=FaultRule(reaction=Reaction.DISARM)))
    async with supervised(config) as (s, _):
        assert (await s.submit("start")).accepted
        await s.rig.clock.advance(0.5)
        _leak(s)
        await advance_until(s.rig.clock, lambda: not s.rig.fake.armed)
        await advance_until(s.rig.clock, lambda: s.output.mode is OutputMode.OFF)
        assert s.ctl.state.value == "failsafe"
        # The run ended by the disarm (the mission did not finish): the mission's reason.
        assert not s.mission.finished
        assert s.ctl.reason == s.mission.status(s.rig.clock.now()).reason
        assert s.ctl.reason == "failsafe leak:autopilot"


async def test_every_active_cause_is_named_in_the_failsafe_reason() -> None:
    async with supervised() as (s, wall):
        assert (await s.submit("start")).accepted
        wall[0] = 0.40  # too close: held (not latched) ...
        await s.rig.clock.advance(2.0)
        assert s.ctl.state.value == "running"
        _leak(s)  # ... then a leak latches
        await advance_until(s.rig.clock, lambda: s.ctl.state.value != "running")
        assert s.ctl.reason == "failsafe surface: leak:autopilot, wall_too_close:wall"
