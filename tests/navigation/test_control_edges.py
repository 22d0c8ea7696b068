"""Control loop edges the main tests leave out, found by mutation testing (room ``control``).

Each test pins something an operator or a plugin author sees: the fused command and its stamp,
the debug record, which behaviours run, the loop's rate and overruns, the log events that name
a finished mission, a failing plugin or an incomplete rule base, and ``exit_reason``.
"""

from __future__ import annotations

import asyncio
from collections.abc import Mapping
from typing import Any

import pytest
import structlog
from pydantic import BaseModel
from structlog.testing import capture_logs

from rovapp.arbiter import Arbiter, ArbiterConfig
from rovapp.bus import Bus, Topic
from rovapp.clock import VirtualClock
from rovapp.config import PluginInstance
from rovapp.control import ControlLoop, NavigationConfig
from rovapp.messages import (
    BehaviourCommand,
    DepthReading,
    Dof,
    FusedCommand,
    HeadingReading,
    Topics,
)
from rovapp.mission import Mission, MissionConfig, MissionTimeouts, Phase
from rovapp.plugins import Lifecycle, PluginContext, PluginInfo, PluginKind

from .test_control import ExplodingBehaviour
from .test_mission import Rig as MissionRig


class Const(ExplodingBehaviour):
    """A behaviour that commands a constant on one DOF and reports a fixed error."""

    def __init__(self, name: str, dof: Dof, value: float, error: float | None = None) -> None:
        super().__init__()
        self.name = name
        self.dofs = frozenset({dof})
        self.dof = dof
        self.value = value
        self.error = error
        self.steps = 0

    def step(self, now: float) -> BehaviourCommand | None:
        self.steps += 1
        return BehaviourCommand(now, self.name, {self.dof: self.value})


class Slow(Const):
    """A behaviour whose step takes ``took`` seconds of virtual time on the cycles listed."""

    def __init__(self, clock: VirtualClock, took: Mapping[int, float]) -> None:
        super().__init__("slow", Dof.SURGE, 0.0)
        self.clock = clock
        self.took = dict(took)

    def step(self, now: float) -> BehaviourCommand | None:
        delay = self.took.get(self.steps, 0.0)
        if delay:
            # time passes while the cycle runs (nobody else sleeps on this clock now)
            assert not self.clock.wake_next(now + delay)
        return super().step(now)


class Failing(Const):
    def step(self, now: float) -> BehaviourCommand | None:
        raise RuntimeError("bug in a plugin")


class Beat:
    def __init__(self) -> None:
        self.beats = 0

    def heartbeat(self) -> None:
        self.beats += 1


def loop_of(
    behaviours: list[Any],
    arbiter: ArbiterConfig | None = None,
    mission: MissionConfig | None = None,
    **kw: Any,
) -> tuple[Bus, VirtualClock, ControlLoop]:
    clock = VirtualClock()
    bus = Bus(clock)
    loop = ControlLoop(
        bus=bus,
        clock=clock,
        mission=Mission(mission or MissionConfig(acquire=False), bus),
        behaviours=behaviours,
        arbiter=Arbiter(arbiter or ArbiterConfig(stick_deadband={})),
        **kw,
    )
    return bus, clock, loop


def only_rule(then: dict[str, float], **extra: Any) -> ArbiterConfig:
    """One rule on the heading error ("large" from 10° to 20°), always fully "small" here."""
    return ArbiterConfig.model_validate(
        {
            "inputs": {"yaw": {"source": "heading", "start": 10, "full": 20}},
            "rules": [{"if": {}, "then": then}],
            "stick_deadband": {},
        }
        | extra
    )


async def run_for(clock: VirtualClock, loop: ControlLoop, seconds: float) -> asyncio.Task[None]:
    task = asyncio.create_task(loop.run(asyncio.Event()), name="test.control")
    await clock.advance(seconds)
    return task


async def stop(task: asyncio.Task[None]) -> None:
    task.cancel()
    await asyncio.gather(task, return_exceptions=True)


# -- the cycle ----------------------------------------------------------------------------------
def test_the_behaviours_errors_drive_the_rule_base() -> None:
    arbiter = ArbiterConfig.model_validate(
        {
            "inputs": {"yaw": {"source": "heading", "start": 10, "full": 20}},
            "rules": [
                {"if": {"yaw": "small"}, "then": {"cruise": 1.0}},
                {"if": {"yaw": "large"}, "then": {"cruise": 0.0}},
            ],
            "stick_deadband": {},
        }
    )
    heading = Const("heading", Dof.YAW, 0.2, error=20.0)  # fully "large"; unknown: ½ each
    cruise = Const("cruise", Dof.SURGE, 0.6)
    bus, _, loop = loop_of([heading, cruise], arbiter)
    debug = bus.queue(Topics.ARBITER_DEBUG, "test")
    fused = loop.cycle(0.0)
    record = debug.poll()
    assert record is not None
    assert record.rule_strengths == {"yaw=small": 0.0, "yaw=large": 1.0}
    assert record.activations == {"heading": 1.0, "cruise": 0.0}  # heading: unruled
    assert fused.surge == 0.0 and fused.yaw == pytest.approx(0.2)
    assert cruise.state is Lifecycle.INACTIVE and heading.state is Lifecycle.ACTIVE


@pytest.mark.parametrize(
    ("activation", "fused_surge", "state"),
    [(0.05, 0.05, Lifecycle.ACTIVE), (0.049, 0.0, Lifecycle.INACTIVE)],
    ids=["at-min-activation", "just-below"],
)
def test_min_activation_keeps_a_behaviour_at_the_floor_and_drops_it_below(
    activation: float, fused_surge: float, state: Lifecycle
) -> None:
    cruise = Const("cruise", Dof.SURGE, 1.0)
    _, _, loop = loop_of([cruise], only_rule({"cruise": activation}, min_activation=0.05))
    cruise.activate()
    fused = loop.cycle(0.0)
    assert fused.surge == pytest.approx(fused_surge)
    assert cruise.state is state


def test_a_switched_off_behaviour_is_deactivated_not_activated() -> None:
    cruise = Const("cruise", Dof.SURGE, 1.0)
    _, _, loop = loop_of([cruise], only_rule({"cruise": 0.0}, min_activation=0.0))
    cruise.activate()
    assert loop.cycle(0.0).surge == 0.0
    assert cruise.state is Lifecycle.INACTIVE


def finish(bus: Bus, mission: Mission, now: float, reason: str) -> None:
    """Abort the mission and let it surface: it is finished (a shallow depth reading)."""
    mission.abort(now, reason)
    bus.publish(Topics.DEPTH, DepthReading(now, 0.0, 0.0, 20.0, "t"))
    mission.step(now)
    assert mission.finished


def test_after_the_mission_the_neutral_command_is_stamped_now() -> None:
    bus, _, loop = loop_of([Const("spin", Dof.YAW, 0.5)])
    finish(bus, loop.mission, 0.5, "test")
    fused = loop.cycle(0.5)
    assert fused == FusedCommand(0.5)
    assert bus.last(Topics.FUSED) == FusedCommand(0.5)


# -- faults -------------------------------------------------------------------------------------
def test_a_failing_behaviour_is_logged_with_its_name() -> None:
    with capture_logs() as logs:
        _, _, loop = loop_of([Failing("boom", Dof.SURGE, 0.0), Const("spin", Dof.YAW, 0.5)])
        loop.cycle(0.0)
    failed = [e for e in logs if e["event"] == "behaviour step failed"]
    assert len(failed) == 1
    assert failed[0]["behaviour"] == "boom" and failed[0]["log_level"] == "error"
    assert failed[0]["exc_info"] is True


# -- the run ------------------------------------------------------------------------------------
def test_the_defaults_are_20_hz_and_exit_on_finish() -> None:
    _, _, loop = loop_of([])
    assert loop.period == pytest.approx(0.05)
    assert loop.exit_on_finish is True
    assert loop.exit_reason == "" and loop.overruns == 0
    slow = ControlLoop(
        bus=loop.bus,
        clock=loop.clock,
        mission=loop.mission,
        behaviours=[],
        arbiter=loop.arbiter,
        rate_hz=0.5,
    )
    assert slow.period == 2.0  # any positive rate


def slow_loop(took: Mapping[int, float]) -> tuple[Bus, VirtualClock, ControlLoop]:
    clock = VirtualClock()
    bus = Bus(clock)
    loop = ControlLoop(
        bus=bus,
        clock=clock,
        mission=Mission(MissionConfig(acquire=False), bus),
        behaviours=[Slow(clock, took)],
        arbiter=Arbiter(ArbiterConfig(stick_deadband={})),
    )
    return bus, clock, loop


async def test_a_slow_cycle_is_an_overrun_and_skips_the_missed_ticks() -> None:
    for trigger in ((), ("sensors.*",)):
        bus, clock, loop = slow_loop({1: 0.12, 4: 0.3})
        loop.trigger = trigger
        debug = bus.queue(Topics.ARBITER_DEBUG, "test", maxsize=100)
        task = await run_for(clock, loop, 0.25)
        stamps = []
        while (d := debug.poll()) is not None:
            stamps.append(round(d.stamp, 6))
        # cycle 1 (t=0.05) takes 0.12 s: the next runs at once at 0.17, not at 0.10 and 0.15
        # in a burst; then one period after it
        assert stamps == [0.0, 0.05, 0.17, 0.22]
        if trigger:
            assert loop.overruns == 0  # event-driven: every wait is measured from the cycle
        else:
            assert loop.overruns == 1
            await clock.advance(0.3)  # cycle 4 (0.22) takes 0.3 s: a second overrun
            assert loop.overruns == 2
        await stop(task)


async def test_a_cycle_that_takes_exactly_one_period_is_no_overrun() -> None:
    _, clock, loop = slow_loop({1: 0.05})
    task = await run_for(clock, loop, 0.3)
    assert loop.overruns == 0
    await stop(task)


async def test_every_trigger_is_counted() -> None:
    bus, clock, loop = loop_of([Const("spin", Dof.YAW, 0.5)], trigger=("sensors.*",))
    task = asyncio.create_task(loop.run(asyncio.Event()), name="test.control")
    await clock.settle()
    for t in (0.01, 0.02, 0.03):
        await clock.advance_to(t)
        bus.publish(Topics.HEADING, HeadingReading(t, 90.0, "t"))
        await clock.settle()
    assert loop.triggered_cycles == 3
    bus.publish(Topic("other.topic", HeadingReading), HeadingReading(0.03, 1.0, "t"))
    await clock.settle()
    assert loop.triggered_cycles == 3
    await stop(task)


async def test_the_last_neutral_command_is_stamped_when_the_loop_ends() -> None:
    bus, clock, loop = loop_of([Const("spin", Dof.YAW, 0.5)])
    task = await run_for(clock, loop, 0.33)
    await stop(task)
    assert bus.last(Topics.FUSED) == FusedCommand(clock.now())
    assert clock.now() == pytest.approx(0.33)


async def test_an_incomplete_rule_base_is_a_warning_naming_the_gaps() -> None:
    arbiter = ArbiterConfig.model_validate(
        {
            "inputs": {"yaw": {"source": "heading", "start": 10, "full": 20}},
            "rules": [{"if": {"yaw": "small"}, "then": {"cruise": 1.0}}],
        }
    )
    with capture_logs() as logs:
        _, clock, loop = loop_of([], arbiter)
        task = await run_for(clock, loop, 0.0)
        await stop(task)
    warnings = [e for e in logs if e["log_level"] == "warning"]
    assert warnings == [
        {
            "event": "rule base has gaps",
            "advice": arbiter.coverage_warning(),
            "missing": [{"yaw": "large"}],
            "log_level": "warning",
        }
    ]
    assert 'if = { yaw = "large" }' in warnings[0]["advice"]


async def test_a_complete_rule_base_is_no_warning() -> None:
    with capture_logs() as logs:
        _, clock, loop = loop_of([], ArbiterConfig())
        task = await run_for(clock, loop, 0.0)
        await stop(task)
    assert [e for e in logs if e["log_level"] == "warning"] == []


def _finished_events(logs: list[dict[str, Any]]) -> list[dict[str, Any]]:
    return [e for e in logs if e["event"] == "mission finished"]


async def test_the_end_of_a_mission_is_logged_once_per_run() -> None:
    """Kept cycling (``exit_on_finish=False``): one "mission finished" a run, not one a cycle."""
    with capture_logs() as logs:
        bus, clock, loop = loop_of([], exit_on_finish=False)
        task = await run_for(clock, loop, 0.1)
        finish(bus, loop.mission, clock.now(), "operator stop")
        await clock.advance(0.5)
        assert len(_finished_events(logs)) == 1
        loop.mission.restart()
        await clock.advance(0.2)
        finish(bus, loop.mission, clock.now(), "operator stop")
        await clock.advance(0.5)
        assert not task.done()
    assert len(_finished_events(logs)) == 2
    assert loop.exit_reason == ""  # it never returned
    await stop(task)


async def test_a_completed_mission_ends_the_run_as_mission_complete() -> None:
    rig = MissionRig(
        MissionConfig(acquire=False, settle_s=0.5, circuits_per_depth=1, depths_m=(0.0,))
    )
    for _ in range(4):
        await rig.corner()
    assert rig.mission.phase is Phase.SURFACE
    rig.depth = 0.05
    await rig.run(0.2)
    assert rig.mission.finished and not rig.mission.aborted
    with capture_logs() as logs:
        loop = ControlLoop(
            bus=rig.bus, clock=rig.clock, mission=rig.mission, behaviours=[], arbiter=Arbiter()
        )
        await loop.run(asyncio.Event())  # returns on its first cycle
    assert loop.exit_reason == "mission complete"
    assert _finished_events(logs) == [
        {
            "event": "mission finished",
            "circuits": 1,
            "planned": 1,
            "aborted": False,
            "reason": "",
            "log_level": "info",
        }
    ]


async def test_a_timed_out_mission_ends_the_run_with_its_reason() -> None:
    cfg = MissionConfig(acquire=False, timeouts=MissionTimeouts(approach_s=0.5, surface_s=0.5))
    with capture_logs() as logs:
        _, clock, loop = loop_of([], mission=cfg)
        assert loop.exit_reason == ""
        task = asyncio.create_task(loop.run(asyncio.Event()), name="test.control")
        for _ in range(40):
            if task.done():
                break
            await clock.advance(0.05)
    assert task.done() and task.exception() is None
    assert loop.exit_reason == "approach timeout"
    assert _finished_events(logs) == [
        {
            "event": "mission finished",
            "circuits": 0,
            "planned": 4,
            "aborted": True,
            "reason": "approach timeout",
            "log_level": "info",
        }
    ]


# -- built from configuration ---------------------------------------------------------------------
class Recorder(Const):
    """A behaviour plugin that keeps the context the loop built it with."""

    class Config(BaseModel):
        pass

    def __init__(self, config: BaseModel, ctx: PluginContext) -> None:
        super().__init__(ctx.name, Dof.YAW, 0.4)
        self.ctx = ctx


async def test_from_config_hands_each_plugin_its_context_and_wires_the_loop() -> None:
    info = PluginInfo(PluginKind.BEHAVIOUR, "recorder", "tests", "0", "tests:Recorder", Recorder)
    instances = [PluginInstance(n, info, Recorder.Config()) for n in ("rec_a", "rec_b")]
    clock = VirtualClock()
    bus = Bus(clock)
    beat = Beat()
    partial = ArbiterConfig.model_validate(
        {
            "inputs": {"yaw": {"source": "rec_a", "start": 10, "full": 20}},
            "rules": [{"if": {"yaw": "small"}, "then": {"rec_a": 1.0}}],
            "stick_deadband": {},
        }
    )
    nav = NavigationConfig(arbiter=partial, mission=MissionConfig(acquire=False))
    with capture_logs() as logs:
        loop = ControlLoop.from_config(
            nav,
            instances,
            bus=bus,
            clock=clock,
            rate_hz=10.0,
            services={"extra": 1},
            log=structlog.get_logger().bind(run="r7"),
            heartbeat=beat,
            exit_on_finish=False,
        )
        a, b = loop.behaviours
        assert (a.ctx.name, b.ctx.name) == ("rec_a", "rec_b")
        assert a.ctx.bus is bus and a.ctx.clock is clock
        assert a.ctx.services == {"extra": 1, "mission": loop.mission}
        a.ctx.log.info("hello")
        task = await run_for(clock, loop, 0.95)
        assert loop.cycles == 10 and beat.beats == 10  # 10 Hz, a heartbeat per cycle
        fused = bus.last(Topics.FUSED)
        assert fused is not None and fused.yaw == pytest.approx(0.8)  # no dead band: nav's
        finish(bus, loop.mission, clock.now(), "test")
        await clock.advance(0.5)
        assert not task.done()  # exit_on_finish=False: keeps cycling
        await stop(task)
    assert {
        "event": "hello",
        "kind": "behaviour",
        "plugin": "rec_a",
        "run": "r7",
        "log_level": "info",
    } in logs
    warning = next(e for e in logs if e["log_level"] == "warning")
    assert warning["kind"] == "control" and warning["run"] == "r7"
