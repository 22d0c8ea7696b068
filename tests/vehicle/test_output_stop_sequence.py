"""The output stage's stop sequence, its disarm and its counters, as the autopilot saw them.

Every assertion is on what left for the vehicle (the RC overrides and COMMAND_LONGs the fake
ArduSub received), on the counters ``rovapp status`` and the bench report read, or on the
structured log events an operator reads in journald (docs/runbook.md).
"""

from __future__ import annotations

import asyncio
from typing import Any

import pytest
import structlog
from structlog.testing import capture_logs

from rovapp.messages import FusedCommand, Topics
from rovapp.vehicle import OutputStage, VehicleConfig, VehicleLinkLostError
from rovapp.vehicle.config import OutputConfig
from rovapp.vehicle.fakes import FakeArduSub
from rovapp.vehicle.output import OutputMode, RcOverrideWriter

from .conftest import Rig, fake_rig, run_until
from .test_output import NEUTRAL8, arm, drive, start

DISARM = 400  # MAV_CMD_COMPONENT_ARM_DISARM


def disarms(rig: Rig) -> list[tuple[float, tuple[float, ...]]]:
    """(time, params) of every disarm COMMAND_LONG the autopilot received."""
    return [(t, p) for t, cmd, p in rig.fake.commands if cmd == DISARM and p[0] == 0.0]


def events(logs: list[dict[str, Any]], name: str) -> list[dict[str, Any]]:
    return [e for e in logs if e["event"] == name]


async def timed_safe_stop(rig: Rig, stage: OutputStage) -> tuple[asyncio.Task[None], float]:
    """Run ``stage.safe_stop()`` to its end in 10 ms steps; the task and the time it took."""
    t0 = rig.clock.now()
    done = asyncio.create_task(stage.safe_stop())
    await run_until(rig.clock, done.done, step=0.01)
    return done, rig.clock.now() - t0


class DenyingArduSub(FakeArduSub):
    """Refuses a plain disarm with 2 DENIED (``deny_forced``: a forced one too; ``mute_forced``:
    a forced one is never answered)."""

    deny_forced = False
    mute_forced = False

    def _command(self, msg: Any, src: tuple[int, int], now: float) -> list[bytes]:
        if int(msg.command) == DISARM and msg.param1 == 0.0:
            forced = msg.param2 == 21196.0
            if not forced or self.deny_forced or self.mute_forced:
                self.commands.append((now, DISARM, (msg.param1, msg.param2, 0, 0, 0, 0, 0)))
                return [] if forced and self.mute_forced else [self._ack(DISARM, 2, src)]
        return super()._command(msg, src, now)


class MuteDisarmArduSub(FakeArduSub):
    """Records a disarm but never answers it (a lost ACK, every time)."""

    def _command(self, msg: Any, src: tuple[int, int], now: float) -> list[bytes]:
        out = super()._command(msg, src, now)
        if int(msg.command) == DISARM and msg.param1 == 0.0:
            self.armed = True  # nothing happened on the vehicle either
            return []
        return out


async def test_a_new_stage_has_sent_and_counted_nothing() -> None:
    async with fake_rig() as rig:
        stage = OutputStage(rig.link, rig.bus, rig.clock, rig.link.config.output)
        assert (stage.frames, stage.command_frames, stage.neutral_frames) == (0, 0, 0)
        assert (stage.watchdog_trips, stage.releases, stage.held_back) == (0, 0, 0)
        assert stage.last_drive_at is None and stage.stopped_because is None
        assert stage.mode is OutputMode.DRIVE and stage.latched is False
        stage.request_stop()  # before run(): nothing to wake, and no error
        assert isinstance(stage.writer, RcOverrideWriter)
        # ch3-ch6 centred, every other channel left alone
        assert stage.writer.last == [65535] * 2 + [1500] * 4 + [65535] * 12


async def test_only_a_vehicle_link_has_a_default_writer() -> None:
    async with fake_rig() as rig:
        not_a_link: Any = object()
        with pytest.raises(
            TypeError, match=r"^only VehicleLink has a default writer; pass writer=$"
        ):
            OutputStage(not_a_link, rig.bus, rig.clock, OutputConfig())
        writer = RcOverrideWriter(rig.link, OutputConfig())
        stage = OutputStage(not_a_link, rig.bus, rig.clock, OutputConfig(), writer=writer)
        assert stage.writer is writer


@pytest.mark.parametrize("frames", [1, 3, 20])
async def test_stop_sends_exactly_stop_neutral_frames_back_to_back_then_disarms(
    frames: int,
) -> None:
    output = OutputConfig(stop_neutral_frames=frames)
    async with fake_rig(VehicleConfig(output=output)) as rig:
        await arm(rig)
        stage, task = start(rig)
        with capture_logs() as logs:
            await drive(rig, 0.5, surge=0.5)
            stage.request_stop()
            await run_until(rig.clock, task.done)
        driving = [i for i, o in enumerate(rig.fake.overrides) if o.channels != NEUTRAL8]
        tail = rig.fake.overrides[driving[-1] + 1 :]
        assert len(tail) == frames and {o.channels for o in tail} == {NEUTRAL8}
        assert len({o.stamp for o in tail}) == 1  # back to back, in one instant
        (disarm,) = disarms(rig)
        assert disarm[0] >= tail[-1].stamp and disarm[1][1] == 0.0  # not forced: accepted
        assert not rig.fake.armed
        # The loop's frames plus the stop's neutral ones are every frame the autopilot got.
        assert stage.frames + frames == len(rig.fake.overrides)
        neutral = sum(o.channels == NEUTRAL8 for o in rig.fake.overrides)
        assert stage.neutral_frames == neutral
        assert stage.frames - (stage.neutral_frames - frames) == len(driving)
        assert stage.last_drive_at == rig.fake.overrides[driving[-1]].stamp
        (stopping,) = events(logs, "output stopping: neutral, then disarm")
        assert stopping["log_level"] == "warning" and stopping["reason"] == "stop requested"
        assert events(logs, "disarm on stop failed") == []


async def test_disarm_on_stop_false_leaves_the_vehicle_armed_after_neutral() -> None:
    output = OutputConfig(disarm_on_stop=False)
    async with fake_rig(VehicleConfig(output=output)) as rig:
        await arm(rig)
        stage, task = start(rig)
        await drive(rig, 0.3, heave=0.5)
        stage.request_stop()
        await run_until(rig.clock, task.done)
        await rig.clock.advance(1.0)
        assert rig.fake.overrides[-1].channels == NEUTRAL8
        assert disarms(rig) == [] and rig.fake.armed


async def test_a_refused_disarm_is_forced() -> None:
    async with fake_rig(fake=DenyingArduSub()) as rig:
        await arm(rig)
        stage, task = start(rig)
        await drive(rig, 0.3, surge=0.4)
        with capture_logs() as logs:
            _, took = await timed_safe_stop(rig, stage)
            assert took <= 0.02  # done at the forced ACK: no HEARTBEAT wait
            stage.request_stop()
            await run_until(rig.clock, task.done)
        # First the plain disarm (DENIED), then param2 = 21196 (forced), nothing more.
        assert [p[1] for _, p in disarms(rig)] == [0.0, 21196.0]
        assert not rig.fake.armed
        assert events(logs, "disarm on stop failed") == []


async def test_an_unanswered_forced_disarm_is_sent_twice_0_2_s_apart_then_logged() -> None:
    fake = DenyingArduSub()
    fake.mute_forced = True
    async with fake_rig(fake=fake) as rig:
        await arm(rig)
        stage, task = start(rig)
        await drive(rig, 0.3, surge=0.4)
        with capture_logs() as logs:
            _, took = await timed_safe_stop(rig, stage)
        sent = disarms(rig)
        assert [p[1] for _, p in sent] == [0.0, 21196.0, 21196.0]
        assert sent[2][0] - sent[1][0] == pytest.approx(0.2, abs=0.011)
        assert took == pytest.approx(0.4, abs=0.03)
        (failed,) = events(logs, "disarm on stop failed")
        assert failed["error"] == "disarm: no answer after 2 attempt(s), 0.20 s each"
        task.cancel()
        await run_until(rig.clock, task.done)


async def test_a_disarm_refused_even_forced_is_logged_and_retried_at_the_exit() -> None:
    fake = DenyingArduSub()
    fake.deny_forced = True
    async with fake_rig(fake=fake) as rig:
        await arm(rig)
        stage, task = start(rig)
        await drive(rig, 0.3, sway=0.4)
        with capture_logs() as logs:
            done = asyncio.create_task(stage.safe_stop())
            await run_until(rig.clock, done.done)
            mark = len(rig.fake.overrides)
            # Not disarmed, the link is up: the run loop's own exit tries the disarm again,
            # but it is the same stop (no second "stopping" line, no second neutral burst).
            task.cancel()
            await run_until(rig.clock, task.done)
        assert rig.fake.armed
        assert [p[1] for _, p in disarms(rig)] == [0.0, 21196.0] * 2
        assert len(rig.fake.overrides) == mark
        failed = events(logs, "disarm on stop failed")
        assert len(failed) == 2 and all(e["log_level"] == "error" for e in failed)
        assert "DENIED" in failed[0]["error"] and "disarm" in failed[0]["error"]
        assert all("reason" not in e for e in failed)  # on a live link: a real failure
        reasons = [e["reason"] for e in events(logs, "output stopping: neutral, then disarm")]
        assert reasons == ["safe_stop() called"]
        (again,) = events(logs, "output stop: disarm tried again")
        assert again["reason"] == "cancelled" and again["log_level"] == "warning"


async def test_an_unanswered_disarm_is_sent_twice_0_2_s_apart_then_logged() -> None:
    async with fake_rig(fake=MuteDisarmArduSub()) as rig:
        await arm(rig)
        stage, task = start(rig)
        await drive(rig, 0.3, yaw=0.4)
        with capture_logs() as logs:
            _, took = await timed_safe_stop(rig, stage)
        sent = disarms(rig)
        assert len(sent) == 2  # one retry
        assert sent[1][0] - sent[0][0] == pytest.approx(0.2, abs=0.011)
        assert took == pytest.approx(0.4, abs=0.03)  # 2 x 0.2 s, not the link's 0.5 s x 4
        (failed,) = events(logs, "disarm on stop failed")
        assert failed["error"] == "disarm: no answer after 2 attempt(s), 0.20 s each"
        task.cancel()
        await run_until(rig.clock, task.done)


async def test_the_stop_does_not_wait_for_the_disarmed_heartbeat() -> None:
    """confirm=False: the disarm is done at its ACK; the 1 Hz HEARTBEAT may come 1 s later."""
    async with fake_rig() as rig:
        await arm(rig)
        stage, task = start(rig)
        await drive(rig, 0.3, surge=0.2)
        done, took = await timed_safe_stop(rig, stage)
        assert took <= 0.02
        assert not rig.fake.armed and done.exception() is None
        # safe_stop() disarmed: the run loop's exit adds no frame and no second disarm.
        mark = len(rig.fake.overrides)
        task.cancel()
        await run_until(rig.clock, task.done)
        assert len(disarms(rig)) == 1 and len(rig.fake.overrides) == mark


class ClosedNeutralWriter(RcOverrideWriter):
    """The transport closed under the writer: neutral cannot be sent any more."""

    async def neutral(self) -> None:
        raise ConnectionError("transport closed")


async def test_a_closed_transport_at_the_stop_is_logged_and_nothing_more_is_tried() -> None:
    async with fake_rig() as rig:
        await arm(rig)
        cfg = rig.link.config.output
        stage = OutputStage(
            rig.link, rig.bus, rig.clock, cfg, writer=ClosedNeutralWriter(rig.link, cfg)
        )
        task = asyncio.create_task(stage.run(), name="test.output")
        rig.tasks.append(task)
        with capture_logs() as logs:
            await drive(rig, 0.3, surge=0.3)
            stage.request_stop()
            await run_until(rig.clock, task.done)
        (closed,) = events(logs, "transport closed before neutral could be sent")
        assert closed["log_level"] == "error"
        assert disarms(rig) == [] and rig.fake.armed and stage.neutral_frames == 0


@pytest.mark.parametrize(
    ("how", "reason"),
    [
        ("cancel", "cancelled"),
        ("crash", "crash: RuntimeError('mapping bug')"),
        ("heartbeat", "autopilot heartbeat lost"),
    ],
)
async def test_every_exit_logs_its_reason(how: str, reason: str) -> None:
    async with fake_rig() as rig:
        await arm(rig)
        cfg = rig.link.config.output

        class Crashing(RcOverrideWriter):
            async def write(self, cmd: FusedCommand) -> None:
                if how == "crash" and rig.clock.now() > 0.2 + t0:
                    raise RuntimeError("mapping bug")
                await super().write(cmd)

        t0 = rig.clock.now()
        stage = OutputStage(rig.link, rig.bus, rig.clock, cfg, writer=Crashing(rig.link, cfg))
        task = asyncio.create_task(stage.run(), name="test.output")
        rig.tasks.append(task)
        with capture_logs() as logs:
            await drive(rig, 0.5, surge=0.3)
            if how == "cancel":
                task.cancel()
            elif how == "heartbeat":
                rig.fake.silent = True
                await drive(rig, 5.0, surge=0.3)
            await run_until(rig.clock, task.done)
        assert stage.stopped_because == reason
        (stopping,) = events(logs, "output stopping: neutral, then disarm")
        assert stopping["reason"] == reason
        if how == "heartbeat":
            exc = task.exception()
            assert isinstance(exc, VehicleLinkLostError)
            assert str(exc) == "autopilot HEARTBEAT lost; sent neutral and disarm"


async def test_the_subscription_is_named_for_the_bus_statistics_and_closed_at_the_exit() -> None:
    async with fake_rig() as rig:
        stage, task = start(rig)
        await rig.clock.advance(0.1)
        names = [s.name for s in rig.bus.stats(Topics.FUSED).subscribers]
        assert names == ["vehicle.output"]
        stage.request_stop()
        await run_until(rig.clock, task.done)
        assert rig.bus.stats(Topics.FUSED).subscribers == ()
        stage.request_stop()  # after the exit: nothing to wake, and no error
        await stage.set_mode(OutputMode.NEUTRAL)


async def test_ready_is_set_when_the_loop_starts() -> None:
    async with fake_rig() as rig:
        stage = OutputStage(rig.link, rig.bus, rig.clock, rig.link.config.output)
        ready = asyncio.Event()
        task = asyncio.create_task(stage.run(ready), name="test.output")
        rig.tasks.append(task)
        await rig.clock.advance(0.0)
        assert ready.is_set()
        task.cancel()
        await run_until(rig.clock, task.done)


async def test_a_logger_passed_in_is_the_one_used() -> None:
    async with fake_rig() as rig:
        await arm(rig)
        with capture_logs() as logs:
            log = structlog.get_logger().bind(component="custom")
            stage = OutputStage(rig.link, rig.bus, rig.clock, rig.link.config.output, log=log)
            task = asyncio.create_task(stage.run(), name="test.output")
            rig.tasks.append(task)
            await drive(rig, 0.2, surge=0.1)
            stage.request_stop()
            await run_until(rig.clock, task.done)
        (stopping,) = events(logs, "output stopping: neutral, then disarm")
        assert stopping["component"] == "custom"
