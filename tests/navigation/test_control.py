"""Control loop: rate on the injected clock, fusion output, starvation, faults, shutdown."""

from __future__ import annotations

import asyncio

import pytest

from rovapp.arbiter import Arbiter
from rovapp.bus import BoundedQueue, Bus, Topic
from rovapp.clock import VirtualClock
from rovapp.config import parse_config
from rovapp.control import ControlLoop, NavigationConfig
from rovapp.messages import (
    ArbiterDebug,
    BehaviourCommand,
    DepthReading,
    Dof,
    FusedCommand,
    HeadingReading,
    RangeReading,
    Topics,
)
from rovapp.mission import Mission, MissionConfig, MissionTimeouts
from rovapp.plugins import Lifecycle

from .scans import scan, wall_ranges

ALL = {"heading": {}, "depth": {}, "edge": {}, "cruise": {}, "contour": {}}


def build(mission: MissionConfig | None = None) -> tuple[Bus, VirtualClock, ControlLoop]:
    clock = VirtualClock()
    bus = Bus(clock)
    loaded = parse_config({"behaviours": ALL}, "<test>")
    nav = NavigationConfig(mission=mission or MissionConfig(acquire=False))
    return bus, clock, ControlLoop.from_config(nav, loaded.behaviours, bus=bus, clock=clock)


def feed(bus: Bus, now: float, depth: float = 0.4, distance: float = 0.5) -> None:
    bus.publish(Topics.HEADING, HeadingReading(now, 90.0, "t"))
    bus.publish(Topics.DEPTH, DepthReading(now, depth, 0.0, 20.0, "t"))
    bus.publish(Topics.PING1D, RangeReading(now, distance, 1.0))
    bus.publish(Topics.SONAR, scan(now, wall_ranges(distance + 0.17)))


async def test_a_starved_loop_publishes_zero_commands() -> None:
    bus, _, loop = build()
    await loop.prepare()
    for b in loop.behaviours:
        b.activate()
    fused = loop.cycle(0.0)
    assert (fused.surge, fused.sway, fused.heave, fused.yaw) == (0.0, 0.0, 0.0, 0.0)
    debug = bus.last(Topics.ARBITER_DEBUG)
    assert debug is not None and debug.fused == fused
    assert set(debug.activations) == set(ALL)


async def test_fed_behaviours_are_fused() -> None:
    bus, _, loop = build()
    await loop.prepare()
    for b in loop.behaviours:
        b.activate()
    feed(bus, 0.0, depth=1.0, distance=0.5)  # too shallow (d_ref 0.4 → up) and too close
    fused = loop.cycle(0.0)
    assert fused.heave < 0  # up
    assert fused.sway > 0  # away from the port wall
    assert fused.surge == 0.0  # approach phase: no cruise yet
    assert bus.last(Topics.FUSED) == fused


async def test_run_ticks_on_the_virtual_clock_and_ends_neutral() -> None:
    bus, clock, loop = build()
    out = bus.queue(Topics.FUSED, "test", maxsize=1000)
    ready = asyncio.Event()
    await loop.prepare()
    task = asyncio.create_task(loop.run(ready), name="test.control")
    await clock.settle()
    assert ready.is_set()
    for _ in range(20):
        feed(bus, clock.now(), depth=1.0)
        await clock.advance(0.05)
    assert loop.cycles == 21  # t = 0, 0.05, ..., 1.0 at 20 Hz
    task.cancel()
    with pytest.raises(asyncio.CancelledError):
        await task
    messages = []
    while (m := out.poll()) is not None:
        messages.append(m)
    assert len(messages) == 22
    assert messages[-2].heave != 0.0
    last = messages[-1]
    assert (last.surge, last.sway, last.heave, last.yaw) == (0.0, 0.0, 0.0, 0.0)
    assert all(b.state is Lifecycle.INACTIVE for b in loop.behaviours)


async def test_run_returns_when_the_mission_finishes() -> None:
    cfg = MissionConfig(acquire=False, timeouts=MissionTimeouts(approach_s=0.5, surface_s=0.5))
    bus, clock, loop = build(cfg)
    ready = asyncio.Event()
    await loop.prepare()
    task = asyncio.create_task(loop.run(ready), name="test.control")
    for _ in range(40):
        if task.done():
            break
        await clock.advance(0.05)
    assert task.done() and task.exception() is None
    assert loop.mission.finished
    assert bus.last(Topics.FUSED) == FusedCommand(bus.last(Topics.FUSED).stamp)


class ExplodingBehaviour:
    """A broken third-party behaviour: its step always raises."""

    name = "boom"
    dofs = frozenset({Dof.SURGE})

    def __init__(self) -> None:
        self._state = Lifecycle.CONFIGURED

    @property
    def state(self) -> Lifecycle:
        return self._state

    def activate(self) -> None:
        self._state = Lifecycle.ACTIVE

    def deactivate(self) -> None:
        self._state = Lifecycle.INACTIVE

    def step(self, now: float) -> BehaviourCommand | None:
        raise RuntimeError("bug in a plugin")


class ConstantYaw(ExplodingBehaviour):
    name = "spin"
    dofs = frozenset({Dof.YAW})

    def step(self, now: float) -> BehaviourCommand | None:
        return BehaviourCommand(now, self.name, {Dof.YAW: 0.5})


async def test_a_failing_behaviour_is_dropped_not_fatal() -> None:
    clock = VirtualClock()
    bus = Bus(clock)
    mission = Mission(MissionConfig(acquire=False), bus)
    loop = ControlLoop(
        bus=bus,
        clock=clock,
        mission=mission,
        behaviours=[ExplodingBehaviour(), ConstantYaw()],
        arbiter=Arbiter(),
    )
    for b in loop.behaviours:
        b.activate()
    fused = loop.cycle(0.0)
    loop.cycle(0.05)
    assert loop.faults == {"boom": 2, "spin": 0}
    assert fused.yaw == pytest.approx(0.05 + 0.95 * 0.5)  # unruled: activation 1 (yaw dead band)
    assert fused.surge == 0.0


def test_bad_rate_is_rejected() -> None:
    clock = VirtualClock()
    bus = Bus(clock)
    with pytest.raises(ValueError, match="rate"):
        ControlLoop(
            bus=bus,
            clock=clock,
            mission=Mission(MissionConfig(), bus),
            behaviours=[],
            arbiter=Arbiter(),
            rate_hz=0.0,
        )


async def test_stale_sensors_bring_every_command_to_neutral() -> None:
    bus, clock, loop = build(MissionConfig(acquire=False, settle_s=0.0))
    out = bus.latest(Topics.FUSED, "test")
    ready = asyncio.Event()
    await loop.prepare()
    task = asyncio.create_task(loop.run(ready), name="test.control")
    for _ in range(60):  # fed for 3 s: the mission reaches FOLLOW and cruises
        feed(bus, clock.now(), depth=0.5, distance=0.6)
        await clock.advance(0.05)
    moving = out.peek()
    assert loop.mission.phase.value == "follow"
    assert moving is not None and moving.surge > 0 and moving.heave != 0
    stopped_at = clock.now()
    # Every sensor goes silent: the compass, depth and Ping1D limits are 0.5 s, the sonar
    # fallback's 0.6 s.
    while clock.now() - stopped_at < 0.65:
        await clock.advance(0.05)
    last = out.peek()
    assert last is not None and last.stamp > stopped_at
    assert (last.surge, last.sway, last.heave, last.yaw) == (0.0, 0.0, 0.0, 0.0)
    task.cancel()
    await asyncio.gather(task, return_exceptions=True)


async def test_a_reading_starts_a_cycle_at_once_and_silence_one_per_period() -> None:
    clock = VirtualClock()
    bus = Bus(clock)
    loaded = parse_config({"behaviours": ALL}, "<test>")
    nav = NavigationConfig(mission=MissionConfig(acquire=False))
    loop = ControlLoop.from_config(
        nav, loaded.behaviours, bus=bus, clock=clock, trigger=("sensors.*",)
    )
    debug = bus.queue(Topics.ARBITER_DEBUG, "test", maxsize=1000)
    await loop.prepare()
    task = asyncio.create_task(loop.run(asyncio.Event()), name="test.control")
    await clock.settle()
    assert [d.stamp for d in _drain(debug)] == [0.0]  # the first cycle
    await clock.advance(0.013)
    feed(bus, clock.now())  # four readings in one instant: one cycle, at that instant
    await clock.settle()
    assert [d.stamp for d in _drain(debug)] == [0.013]
    assert loop.triggered_cycles == 1
    await clock.advance(0.2)  # silence: a cycle one period after the last, and so on
    stamps = [round(d.stamp, 6) for d in _drain(debug)]
    assert stamps == [0.063, 0.113, 0.163, 0.213]
    bus.publish(Topic("other.topic", HeadingReading), HeadingReading(clock.now(), 1.0, "t"))
    await clock.settle()
    assert _drain(debug) == []  # not a trigger topic
    assert loop.cycles == 6 and loop.triggered_cycles == 1
    task.cancel()
    await asyncio.gather(task, return_exceptions=True)


def _drain(queue: BoundedQueue[ArbiterDebug]) -> list[ArbiterDebug]:
    out = []
    while (item := queue.poll()) is not None:
        out.append(item)
    return out
