"""One stop is one stop sequence, however many parts ask for it (issue 20's stop journal).

On a link loss the loop's own exit, the supervisor's failsafe, the lifecycle and the app's
shutdown all ask the output stage to stop within a second; on SIGTERM the shutdown and then the
loop's cancellation do. The journal (and the wire) must show one stop: one "stopping" line, the
neutral frames, then the disarm, and nothing after it. A stop that fails because the autopilot
is already known lost is a warning that says so; on a live link it stays an error.
"""

from __future__ import annotations

import asyncio
from typing import Any

import structlog
from structlog.testing import capture_logs

from rovapp.vehicle import OutputStage, VehicleLinkLostError
from rovapp.vehicle.output import OutputMode, OutputWriter, RcOverrideWriter

from .conftest import Rig, fake_rig, run_until
from .test_output import NEUTRAL8, arm, drive
from .test_output_stop_sequence import DenyingArduSub, disarms, events

STOPPING = "output stopping: neutral, then disarm"
IDLE = "output stopping: not engaged, nothing sent"
AGAIN = "output stop: disarm tried again"


def output_events(logs: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Every event the output stage logged, in order."""
    return [e for e in logs if e.get("component") == "vehicle.output"]


def start(
    rig: Rig, mode: OutputMode = OutputMode.DRIVE, writer: OutputWriter | None = None
) -> tuple[OutputStage, asyncio.Task[None]]:
    """An output stage whose events carry its component, as under ``rovapp run``."""
    log = structlog.get_logger().bind(component="vehicle.output")
    cfg = rig.link.config.output
    stage = OutputStage(rig.link, rig.bus, rig.clock, cfg, writer=writer, log=log, mode=mode)
    task = asyncio.create_task(stage.run(), name="test.output")
    rig.tasks.append(task)
    return stage, task


async def lose_the_link(rig: Rig, stage: OutputStage) -> None:
    """The autopilot goes quiet while the arbiter still publishes; until the loop has seen it."""
    rig.fake.silent = True
    while stage.stopped_because is None:
        await drive(rig, 0.05, surge=0.4)


async def test_four_stop_requests_on_a_link_loss_are_one_stop_and_no_error() -> None:
    async with fake_rig() as rig:
        await arm(rig)
        stage, task = start(rig)
        await drive(rig, 0.5, surge=0.4)
        with capture_logs() as logs:
            await lose_the_link(rig, stage)
            mark = len(rig.fake.overrides)
            # The loop's exit waits for its disarm's ACK; meanwhile the supervisor and the
            # lifecycle ask for the stop, and then the app's shutdown does.
            late = [asyncio.create_task(stage.safe_stop()) for _ in range(2)]
            await rig.clock.advance(0.0)
            assert not any(t.done() for t in late)  # they wait for the stop under way
            await run_until(rig.clock, lambda: task.done() and all(t.done() for t in late))
            done = asyncio.create_task(stage.shutdown())
            await run_until(rig.clock, done.done)
        assert isinstance(task.exception(), VehicleLinkLostError)
        (stopping,) = events(logs, STOPPING)
        assert stopping["reason"] == "autopilot heartbeat lost"
        # Its neutral frames had left before the others asked; they added no frame.
        frames = rig.link.config.output.stop_neutral_frames
        assert rig.fake.overrides[mark - frames :] == rig.fake.overrides[-frames:]
        assert {o.channels for o in rig.fake.overrides[-frames:]} == {NEUTRAL8}
        assert len(rig.fake.overrides) == mark
        # One disarm (and its one retry), never answered: the autopilot is gone.
        assert [p[1] for _, p in disarms(rig)] == [0.0, 0.0]
        (failed,) = events(logs, "disarm on stop failed")
        assert failed["log_level"] == "warning" and failed["reason"] == "autopilot link lost"
        assert failed["error"] == "disarm: no answer after 2 attempt(s), 0.20 s each"
        assert [e for e in output_events(logs) if e["log_level"] == "error"] == []
        assert events(logs, AGAIN) == [] and events(logs, IDLE) == []


async def test_shutdown_then_the_exit_is_one_stop_neutral_then_disarmed_then_nothing() -> None:
    """SIGTERM while driving: ``App._shutdown`` stops the output, later cancels its task."""
    async with fake_rig() as rig:
        await arm(rig)
        stage, task = start(rig)
        await drive(rig, 0.5, yaw=0.3)
        with capture_logs() as logs:
            done = asyncio.create_task(stage.shutdown())
            await run_until(rig.clock, done.done)
            await drive(rig, 0.3, yaw=0.3)  # the control stage is still being cancelled
            mark = len(rig.fake.overrides)
            task.cancel()
            await run_until(rig.clock, task.done)
        assert len(rig.fake.overrides) == mark  # the exit sent no second neutral burst
        assert len(disarms(rig)) == 1 and not rig.fake.armed
        names = [e["event"] for e in logs if e["event"] in (STOPPING, "disarmed")]
        assert names == [STOPPING, "disarmed"]
        assert [e["event"] for e in output_events(logs)] == [STOPPING]


async def test_an_idle_shutdown_then_the_exit_say_not_engaged_once() -> None:
    async with fake_rig() as rig:
        await arm(rig)
        stage, task = start(rig, OutputMode.OFF)
        await rig.clock.advance(0.5)
        with capture_logs() as logs:
            done = asyncio.create_task(stage.shutdown())
            await run_until(rig.clock, done.done)
            task.cancel()
            await run_until(rig.clock, task.done)
        (idle,) = events(logs, IDLE)
        assert idle["reason"] == "app shutdown" and idle["log_level"] == "info"
        assert output_events(logs) == [idle]
        assert rig.fake.overrides == [] and disarms(rig) == [] and rig.fake.armed


async def test_a_closed_transport_after_the_link_is_lost_is_a_warning_with_the_reason() -> None:
    async with fake_rig() as rig:
        await arm(rig)
        fake = rig.fake

        class ClosedWithTheLink(RcOverrideWriter):
            """The transport is closed once the autopilot is gone (as a link task's end does)."""

            async def neutral(self) -> None:
                if fake.silent:
                    raise ConnectionError("transport closed")
                await super().neutral()

        stage, task = start(rig, writer=ClosedWithTheLink(rig.link, rig.link.config.output))
        await drive(rig, 0.3, surge=0.3)
        with capture_logs() as logs:
            await lose_the_link(rig, stage)
            await run_until(rig.clock, task.done)
        (closed,) = events(logs, "transport closed before neutral could be sent")
        assert closed["log_level"] == "warning" and closed["reason"] == "autopilot link lost"
        assert disarms(rig) == [] and isinstance(task.exception(), VehicleLinkLostError)
        assert [e for e in output_events(logs) if e["log_level"] == "error"] == []


async def test_a_failed_disarm_is_not_tried_again_once_the_link_is_lost() -> None:
    fake = DenyingArduSub()
    fake.deny_forced = True
    async with fake_rig(fake=fake) as rig:
        await arm(rig)
        stage, task = start(rig)
        await drive(rig, 0.3, surge=0.5)
        with capture_logs() as logs:
            done = asyncio.create_task(stage.safe_stop())
            await run_until(rig.clock, done.done)
            await lose_the_link(rig, stage)
            await run_until(rig.clock, task.done)
        assert [p[1] for _, p in disarms(rig)] == [0.0, 21196.0]  # the first stop's only
        (failed,) = events(logs, "disarm on stop failed")
        assert failed["log_level"] == "error" and "reason" not in failed  # the link was up
        assert len(events(logs, STOPPING)) == 1 and events(logs, AGAIN) == []


async def test_a_stop_after_engaging_again_is_a_whole_new_stop() -> None:
    async with fake_rig() as rig:
        await arm(rig)
        stage, task = start(rig)
        await drive(rig, 0.3, surge=0.5)
        done = asyncio.create_task(stage.safe_stop())
        await run_until(rig.clock, done.done)
        # START after the stop: re-armed, driving again, then stopped again.
        await arm(rig)
        await stage.set_mode(OutputMode.DRIVE)
        await drive(rig, 0.3, surge=0.5)
        with capture_logs() as logs:
            mark = len(rig.fake.overrides)
            stage.request_stop()
            await run_until(rig.clock, task.done)
        frames = rig.link.config.output.stop_neutral_frames
        assert [o.channels for o in rig.fake.overrides[mark:]] == [NEUTRAL8] * frames
        (stopping,) = events(logs, STOPPING)
        assert stopping["reason"] == "stop requested"
        assert len(disarms(rig)) == 2 and not rig.fake.armed
