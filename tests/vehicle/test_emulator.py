"""The link and output stage against the simulator's ArduSub emulator, in lockstep.

Everything is asserted on what the emulator received (its RC inputs, motors and arm state).
"""

from __future__ import annotations

import asyncio
from collections.abc import AsyncIterator, Coroutine
from contextlib import asynccontextmanager
from dataclasses import dataclass, field
from typing import Any

import pytest

from rovapp.bus import Bus
from rovapp.clock import VirtualClock
from rovapp.messages import FusedCommand, Topics
from rovapp.sim.config import SimConfig
from rovapp.sim.runner import SimRunner
from rovapp.vehicle import (
    CommandRejectedError,
    OutputStage,
    VehicleConfig,
    VehicleLink,
    VehicleLinkLostError,
)
from rovapp.vehicle.fakes import CuttableTransport

from .conftest import run_until

NEUTRAL8 = [1500] * 8


@dataclass
class SimRig:
    clock: VirtualClock
    bus: Bus
    runner: SimRunner
    link: VehicleLink
    wire: CuttableTransport
    tasks: list[asyncio.Task[None]] = field(default_factory=list)

    def channels(self) -> list[int]:
        return self.runner.autopilot.channels(self.clock.now())

    def start_output(self) -> tuple[OutputStage, asyncio.Task[None]]:
        stage = OutputStage(self.link, self.bus, self.clock, self.link.config.output)
        task = asyncio.create_task(stage.run(), name="test.output")
        self.tasks.append(task)
        return stage, task


@asynccontextmanager
async def sim_rig(config: VehicleConfig | None = None) -> AsyncIterator[SimRig]:
    clock = VirtualClock()
    bus = Bus(clock)
    runner = SimRunner(SimConfig(), clock, serve=False)
    wire = CuttableTransport(runner.memory_link("mavlink"))
    sim = asyncio.create_task(runner.run(), name="test.sim")
    link = VehicleLink(config or VehicleConfig(), bus, clock, transport=wire)
    rig = SimRig(clock, bus, runner, link, wire)
    try:
        async with link:
            try:
                yield rig
            finally:
                for task in rig.tasks:
                    task.cancel()
                await run_until(clock, lambda: all(t.done() for t in rig.tasks))
    finally:
        runner.stop()
        await clock.advance(0.1)
        await asyncio.gather(sim, return_exceptions=True)


async def call(rig: SimRig, coro: Coroutine[Any, Any, Any]) -> asyncio.Task[Any]:
    task = asyncio.create_task(coro)
    await run_until(rig.clock, task.done)
    return task


async def armed(rig: SimRig) -> None:
    await run_until(rig.clock, lambda: rig.link.link_up)
    (await call(rig, rig.link.arm())).result()
    assert rig.runner.autopilot.armed


async def drive(rig: SimRig, seconds: float, **dofs: float) -> None:
    end = rig.clock.now() + seconds
    while rig.clock.now() < end - 1e-9:
        rig.bus.publish(Topics.FUSED, FusedCommand(rig.clock.now(), **dofs))
        await rig.clock.advance(0.05)


async def test_arm_through_boot_refusal_modes_and_streams() -> None:
    async with sim_rig() as rig:
        await armed(rig)  # the emulator refuses arming during its boot time, like ArduSub
        assert any("unhealthy" in text for _, _, text in rig.link.statustext)
        (await call(rig, rig.link.set_mode("ALT_HOLD"))).result()
        assert rig.link.status().mode == "ALT_HOLD"
        refused = await call(rig, rig.link.set_mode("AUTO"))
        with pytest.raises(CommandRejectedError):
            refused.result()
        (await call(rig, rig.link.set_mode("MANUAL"))).result()
        streams = await call(rig, rig.link.request_streams())
        assert set(streams.result().values()) == {0}  # every SET_MESSAGE_INTERVAL ACCEPTED
        telemetry = rig.bus.stats(Topics.TELEMETRY)
        assert telemetry.count > 0 and rig.bus.last(Topics.ATTITUDE) is not None
        (await call(rig, rig.link.disarm())).result()
        assert not rig.runner.autopilot.armed


async def test_override_moves_the_motors_as_the_mixer_says() -> None:
    async with sim_rig() as rig:
        await armed(rig)
        rig.start_output()
        await drive(rig, 0.5, surge=0.5)
        assert rig.channels()[4] == 1700
        assert rig.runner.autopilot.motors == [1300.0, 1300.0, 1700.0, 1700.0, 1500.0, 1500.0]
        await drive(rig, 0.5, heave=0.5)  # + = down: ch3 below 1500, verticals push down
        assert rig.channels()[2] == 1300
        assert rig.runner.autopilot.motors[4:] == [1700.0, 1700.0]


async def test_watchdog_neutral_on_the_emulator_within_the_deadline() -> None:
    async with sim_rig() as rig:
        await armed(rig)
        rig.start_output()
        await drive(rig, 0.5, yaw=0.8)
        last_cmd = rig.clock.now() - 0.05
        while rig.channels() != NEUTRAL8:
            await rig.clock.advance(0.01)
            assert rig.clock.now() - last_cmd < 2.0
        cfg = rig.link.config.output
        assert rig.clock.now() - last_cmd <= cfg.watchdog_s + 1.0 / cfg.rate_hz + 0.011
        assert rig.runner.autopilot.armed  # stale command: neutral, not a stop


async def test_heartbeat_loss_neutral_and_disarm_on_the_emulator() -> None:
    async with sim_rig() as rig:
        await armed(rig)
        _, task = rig.start_output()
        await drive(rig, 0.5, surge=0.9)
        rig.wire.cut_receive = True  # the autopilot's side of the tether goes quiet
        cut = rig.clock.now()
        while not task.done():
            await drive(rig, 0.05, surge=0.9)
            assert rig.clock.now() - cut < 10.0
        assert isinstance(task.exception(), VehicleLinkLostError)
        await rig.clock.advance(0.1)
        assert rig.channels() == NEUTRAL8
        assert not rig.runner.autopilot.armed  # the disarm got through; only its ACK was lost
        assert rig.clock.now() - cut <= rig.link.config.heartbeat_timeout_s + 1.5


@pytest.mark.parametrize("cancel_after", [0.0, 0.02, 0.3, 1.0])
async def test_cancellation_at_any_point_leaves_neutral_and_disarmed(cancel_after: float) -> None:
    async with sim_rig() as rig:
        await armed(rig)
        _, task = rig.start_output()
        await rig.clock.advance(0.0)
        if cancel_after:
            await drive(rig, cancel_after, surge=-0.7, sway=0.4)
        task.cancel()
        await run_until(rig.clock, task.done)
        await rig.clock.advance(0.05)
        assert rig.channels() == NEUTRAL8
        assert not rig.runner.autopilot.armed


async def test_cancelling_arm_midway_leaves_no_pending_command() -> None:
    async with sim_rig() as rig:
        await run_until(rig.clock, lambda: rig.link.link_up)
        arm = asyncio.create_task(rig.link.arm())
        await rig.clock.advance(0.3)  # inside the boot refusal retries
        arm.cancel()
        await run_until(rig.clock, arm.done)
        # The next command works normally: nothing was left waiting for the old ACK.
        (await call(rig, rig.link.set_mode("STABILIZE"))).result()
        assert rig.link.status().mode == "STABILIZE"


async def test_silence_timeout_detects_a_dead_downlink_within_half_a_second() -> None:
    config = VehicleConfig(silence_timeout_s=0.3)
    async with sim_rig(config) as rig:
        await armed(rig)
        _, task = rig.start_output()
        await drive(rig, 0.5, surge=0.9)
        rig.wire.cut_receive = True
        cut = rig.clock.now()
        while rig.channels() != NEUTRAL8:
            await drive(rig, 0.05, surge=0.9)
            assert rig.clock.now() - cut < 5.0
        # silence 0.3 s + monitor period 0.1 s + one output cycle: neutral well within 0.5 s
        assert rig.clock.now() - cut <= 0.5
        await run_until(rig.clock, task.done)
        assert isinstance(task.exception(), VehicleLinkLostError)
        assert not rig.runner.autopilot.armed


async def test_service_form_safe_stop_latches_neutral() -> None:
    # How rovapp.app drives it: link.run(ready) and stage.run(ready) as tasks, then on SIGTERM
    # safe_stop() first and cancellation of everything afterwards.
    clock = VirtualClock()
    bus = Bus(clock)
    runner = SimRunner(SimConfig(), clock, serve=False)
    sim = asyncio.create_task(runner.run(), name="test.sim")
    config = VehicleConfig()
    link = VehicleLink(config, bus, clock, transport=runner.memory_link("mavlink"))
    link_ready = asyncio.Event()
    link_task = asyncio.create_task(link.run(link_ready), name=link.name)
    await run_until(clock, link_ready.is_set)
    await_arm = asyncio.create_task(link.arm())
    await run_until(clock, await_arm.done)
    stage = OutputStage(link, bus, clock, config.output)
    stage_task = asyncio.create_task(stage.run(), name=stage.name)
    end = clock.now() + 0.5
    while clock.now() < end:
        bus.publish(Topics.FUSED, FusedCommand(clock.now(), surge=0.6))
        await clock.advance(0.05)
    assert runner.autopilot.channels(clock.now())[4] == 1740
    stop = asyncio.create_task(stage.safe_stop())
    await run_until(clock, stop.done)
    assert stage.latched and not runner.autopilot.armed
    for _ in range(10):  # the arbiter still publishes: the stage stays neutral
        bus.publish(Topics.FUSED, FusedCommand(clock.now(), surge=0.6))
        await clock.advance(0.05)
    assert runner.autopilot.channels(clock.now()) == NEUTRAL8
    for task in (stage_task, link_task):
        task.cancel()
    await run_until(clock, lambda: stage_task.done() and link_task.done())
    runner.stop()
    await clock.advance(0.1)
    await sim


async def test_link_and_output_cancelled_together_still_neutral_and_disarmed() -> None:
    clock = VirtualClock()
    bus = Bus(clock)
    runner = SimRunner(SimConfig(), clock, serve=False)
    sim = asyncio.create_task(runner.run(), name="test.sim")
    config = VehicleConfig()
    link = VehicleLink(config, bus, clock, transport=runner.memory_link("mavlink"))
    ready = asyncio.Event()
    link_task = asyncio.create_task(link.run(ready), name=link.name)
    await run_until(clock, ready.is_set)
    arm = asyncio.create_task(link.arm())
    await run_until(clock, arm.done)
    stage = OutputStage(link, bus, clock, config.output)
    stage_task = asyncio.create_task(stage.run(), name=stage.name)
    for _ in range(3):
        await clock.advance(0.05)
        bus.publish(Topics.FUSED, FusedCommand(clock.now(), sway=-0.8))
    await clock.advance(0.05)
    assert runner.autopilot.channels(clock.now())[5] == 1180
    link_task.cancel()  # a crash elsewhere: the task group cancels both in one step
    stage_task.cancel()
    await run_until(clock, lambda: stage_task.done() and link_task.done())
    assert runner.autopilot.channels(clock.now()) == NEUTRAL8
    assert not runner.autopilot.armed
    assert stage.stopped_because == "cancelled"
    runner.stop()
    await clock.advance(0.1)
    await sim
