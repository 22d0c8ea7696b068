"""The output stage's modes, hold-back and watchdog boundaries, on the wire.

``off`` / ``neutral`` / ``drive`` (set by the lifecycle), the release frames of a hand-over,
the neutral latch of ``safe_stop()``, what the exit does in each mode, ``hold_back`` at its
boundary, and the watchdog at exactly ``watchdog_s``. The raw override values are decoded
from the bytes the app sent (the fake autopilot applies a release as 1500 and so cannot tell
it from neutral).
"""

from __future__ import annotations

import asyncio

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink
from structlog.testing import capture_logs

from rovapp.messages import FusedCommand, Topics
from rovapp.vehicle import OutputStage, VehicleConfig
from rovapp.vehicle.config import DofOutputConfig, OutputConfig
from rovapp.vehicle.output import (
    OutputMode,
    RcOverrideWriter,
    dof_pwm,
    driven_channels,
    release_channels,
)

from .conftest import Rig, fake_rig, run_until
from .test_output import NEUTRAL8, arm, drive, start
from .test_output_stop_sequence import DenyingArduSub, disarms, events

UNTOUCHED2 = (65535, 65535)
NEUTRAL18 = (*UNTOUCHED2, 1500, 1500, 1500, 1500, *(65535,) * 12)
RELEASE18 = (*UNTOUCHED2, 0, 0, 0, 0, *(65535,) * 12)


def sent_overrides(rig: Rig) -> list[tuple[int, ...]]:
    """The 18 raw values of every RC_CHANNELS_OVERRIDE the app put on the wire, in order."""
    parser = mavlink.MAVLink(None)
    parser.robust_parsing = True
    out = []
    for data in rig.app_end.sent:
        for msg in parser.parse_buffer(data) or []:
            if msg.get_type() == "RC_CHANNELS_OVERRIDE":
                out.append(tuple(getattr(msg, f"chan{i}_raw") for i in range(1, 19)))
    return out


def test_driven_and_released_channels_of_the_default_map() -> None:
    cfg = OutputConfig()
    assert driven_channels(cfg) == {"surge": 5, "sway": 6, "heave": 3, "yaw": 4}
    assert tuple(release_channels(cfg)) == RELEASE18


def test_a_driven_channel_8_is_released_with_0_the_others_left_alone() -> None:
    cfg = OutputConfig(
        surge=DofOutputConfig(channel=1),
        sway=DofOutputConfig(channel=2),
        heave=DofOutputConfig(channel=7),
        yaw=DofOutputConfig(channel=8),
    )
    values = release_channels(cfg)
    assert len(values) == 18
    assert values[:8] == [0, 0, 65535, 65535, 65535, 65535, 0, 0]
    assert values[8:] == [65535] * 10
    assert driven_channels(cfg) == {"surge": 1, "sway": 2, "heave": 7, "yaw": 8}


@pytest.mark.parametrize("sign", [1, -1])
def test_the_command_clamp_binds_at_plus_minus_one_inside_a_wide_pwm_window(sign: int) -> None:
    """With pwm_min 1000 / pwm_max 2000 only the ±1 clamp keeps a big command at ±400 µs."""
    cfg = OutputConfig(
        pwm_min=1000,
        pwm_max=2000,
        surge=DofOutputConfig(channel=5, gain=2.0),
        sway=DofOutputConfig(channel=6, gain=4.0),
        heave=DofOutputConfig(channel=3, gain=2.0),
        yaw=DofOutputConfig(channel=4, gain=2.0, reversed=True),
    )
    for dof in (cfg.surge, cfg.sway, cfg.heave, cfg.yaw):
        flip = -1 if dof.reversed else 1
        assert dof_pwm(sign * 0.75, dof, cfg) == 1500 + flip * sign * 400
        assert dof_pwm(sign * 9.0, dof, cfg, -1) == 1500 - flip * sign * 400


def test_dof_pwm_without_a_sign_is_the_plain_mapping() -> None:
    cfg = OutputConfig()
    assert dof_pwm(0.5, cfg.surge, cfg) == 1700
    assert dof_pwm(-0.25, cfg.surge, cfg) == 1400


async def test_off_after_drive_sends_neutral_then_release_then_nothing() -> None:
    async with fake_rig() as rig:
        await arm(rig)
        stage, task = start(rig)
        seen: list[tuple[int, ...]] = []
        assert isinstance(stage.writer, RcOverrideWriter)
        stage.writer.listener = lambda values: seen.append(tuple(values))
        await drive(rig, 0.3, surge=0.5)
        before = len(sent_overrides(rig))
        with capture_logs() as logs:
            await stage.set_mode(OutputMode.OFF)
            assert sent_overrides(rig)[before:] == [NEUTRAL18, RELEASE18]
            await drive(rig, 1.0, surge=0.5)  # commands keep coming: nothing is sent
            assert len(sent_overrides(rig)) == before + 2
            await stage.set_mode(OutputMode.OFF)  # already off: no second release
            assert len(sent_overrides(rig)) == before + 2
        assert stage.releases == 1 and stage.mode is OutputMode.OFF
        (released,) = events(logs, "output released")
        assert released["previous"] == "drive" and released["log_level"] == "info"
        # The listener (the pilot-takeover watch) saw every frame, the release included.
        assert seen == sent_overrides(rig)
        assert tuple(stage.writer.last) == RELEASE18  # the writer keeps the last frame sent
        # Leaving while off: nothing sent, no disarm (someone else may drive the vehicle).
        with capture_logs() as logs:
            stage.request_stop()
            await run_until(rig.clock, task.done)
        assert len(sent_overrides(rig)) == before + 2 and disarms(rig) == [] and rig.fake.armed
        (idle,) = events(logs, "output stopping: not engaged, nothing sent")
        assert idle["reason"] == "stop requested"


async def test_engaging_from_off_without_a_command_is_no_watchdog_trip() -> None:
    """Off sends nothing and drives nothing: a stale command after engaging is no lost one."""
    async with fake_rig() as rig:
        await arm(rig)
        cfg = rig.link.config.output
        stage = OutputStage(rig.link, rig.bus, rig.clock, cfg, mode=OutputMode.OFF)
        task = asyncio.create_task(stage.run(), name="test.output")
        rig.tasks.append(task)
        with capture_logs() as logs:
            await rig.clock.advance(0.5)
            assert sent_overrides(rig) == [] and stage.frames == 0
            await stage.set_mode(OutputMode.DRIVE)
            await rig.clock.advance(0.5)
        assert stage.frames == stage.neutral_frames > 5
        assert stage.watchdog_trips == 0 and events(logs, "no fresh command: neutral") == []
        task.cancel()
        await run_until(rig.clock, task.done)


async def test_a_listener_given_to_the_writer_sees_every_frame() -> None:
    async with fake_rig() as rig:
        await arm(rig)
        seen: list[tuple[int, ...]] = []
        cfg = rig.link.config.output
        writer = RcOverrideWriter(rig.link, cfg, lambda values: seen.append(tuple(values)))
        stage = OutputStage(rig.link, rig.bus, rig.clock, cfg, writer=writer)
        task = asyncio.create_task(stage.run(), name="test.output")
        rig.tasks.append(task)
        await drive(rig, 0.3, surge=0.5)
        await stage.set_mode(OutputMode.OFF)
        stage.request_stop()
        await run_until(rig.clock, task.done)
        assert len(seen) > 5 and seen == sent_overrides(rig)
        assert seen[-2:] == [NEUTRAL18, RELEASE18]


async def test_neutral_to_off_releases_and_off_to_drive_engages_at_once() -> None:
    slow = OutputConfig(rate_hz=2.0)  # a keep-alive only every 0.5 s: "at once" is visible
    async with fake_rig(VehicleConfig(output=slow)) as rig:
        await arm(rig)
        stage, task = start(rig)
        await rig.clock.advance(0.1)
        with capture_logs() as logs:
            await stage.set_mode(OutputMode.NEUTRAL)
            await stage.set_mode(OutputMode.OFF)
        assert [e["previous"] for e in events(logs, "output released")] == ["neutral"]
        assert events(logs, "output engaged") == []  # drive -> neutral is no engagement
        rig.bus.publish(Topics.FUSED, FusedCommand(rig.clock.now(), surge=0.25))
        await rig.clock.advance(0.1)
        count = len(rig.fake.overrides)
        with capture_logs() as logs:
            await stage.set_mode(OutputMode.DRIVE)
            await rig.clock.advance(0.0)
        (engaged,) = events(logs, "output engaged")
        assert engaged["mode"] == "drive"
        # The wake-up: the command (0.1 s old, fresh) left in the same instant, not 0.4 s later.
        assert len(rig.fake.overrides) == count + 1
        assert rig.fake.overrides[-1].channels[4] == 1600
        assert stage.releases == 1
        # The second hand-over is counted too (``rovapp status``: frames_sent).
        before = len(sent_overrides(rig))
        await stage.set_mode(OutputMode.OFF)
        assert sent_overrides(rig)[before:] == [NEUTRAL18, RELEASE18]
        assert stage.releases == 2
        task.cancel()
        await run_until(rig.clock, task.done)


async def test_neutral_mode_centres_a_fresh_command_without_a_watchdog_trip() -> None:
    slow = OutputConfig(rate_hz=2.0)
    async with fake_rig(VehicleConfig(output=slow)) as rig:
        await arm(rig)
        stage, task = start(rig)
        with capture_logs() as logs:
            await drive(rig, 0.3, surge=0.7)
            assert rig.fake.overrides[-1].channels[4] == 1780
            count = len(rig.fake.overrides)
            await stage.set_mode(OutputMode.NEUTRAL)
            await rig.clock.advance(0.0)
            assert len(rig.fake.overrides) == count + 1  # at once
            await drive(rig, 1.0, surge=0.7)
        assert {o.channels for o in rig.fake.overrides[count:]} == {NEUTRAL8}
        assert stage.watchdog_trips == 0 and events(logs, "no fresh command: neutral") == []
        assert rig.fake.armed and stage.mode is OutputMode.NEUTRAL
        task.cancel()
        await run_until(rig.clock, task.done)


async def test_safe_stop_latches_neutral_until_drive_is_set_again() -> None:
    async with fake_rig() as rig:
        await arm(rig)
        stage, task = start(rig)
        await drive(rig, 0.3, yaw=0.5)
        with capture_logs() as logs:
            done = asyncio.create_task(stage.safe_stop())
            await run_until(rig.clock, done.done)
            mark = len(rig.fake.overrides)
            await drive(rig, 1.0, yaw=0.5)  # a stale arbiter keeps publishing
        assert stage.latched is True and not rig.fake.armed
        assert len(rig.fake.overrides) > mark + 10
        assert {o.channels for o in rig.fake.overrides[mark:]} == {NEUTRAL8}
        assert stage.watchdog_trips == 0 and events(logs, "no fresh command: neutral") == []
        (stopping,) = events(logs, "output stopping: neutral, then disarm")
        assert stopping["reason"] == "safe_stop() called"
        # START/RESUME: drive again clears the latch (and the disarm already done).
        await stage.set_mode(OutputMode.DRIVE)
        assert stage.latched is False
        await drive(rig, 0.3, yaw=0.5)
        assert rig.fake.overrides[-1].channels[3] == 1700
        stage.request_stop()
        await run_until(rig.clock, task.done)
        assert len(disarms(rig)) == 2  # the second stop disarms again


async def test_exit_while_off_after_a_failed_safe_stop_tries_only_the_disarm_again() -> None:
    fake = DenyingArduSub()
    fake.deny_forced = True
    async with fake_rig(fake=fake) as rig:
        await arm(rig)
        stage, task = start(rig)
        await drive(rig, 0.3, surge=0.5)
        done = asyncio.create_task(stage.safe_stop())
        await run_until(rig.clock, done.done)
        await stage.set_mode(OutputMode.OFF)  # latched, still armed
        mark = len(sent_overrides(rig))
        stage.request_stop()
        await run_until(rig.clock, task.done)
        # The channels stay released (the stop's neutral frames left before the release).
        assert sent_overrides(rig)[mark:] == []
        assert len(disarms(rig)) == 4  # plain + forced, twice


async def test_exit_while_off_after_a_successful_safe_stop_sends_nothing() -> None:
    async with fake_rig() as rig:
        await arm(rig)
        stage, task = start(rig)
        await drive(rig, 0.3, surge=0.5)
        done = asyncio.create_task(stage.safe_stop())
        await run_until(rig.clock, done.done)
        await stage.set_mode(OutputMode.OFF)
        mark = len(sent_overrides(rig))
        stage.request_stop()
        await run_until(rig.clock, task.done)
        assert len(sent_overrides(rig)) == mark and len(disarms(rig)) == 1


@pytest.mark.parametrize("mode", list(OutputMode))
async def test_shutdown_stops_only_what_it_commands(mode: OutputMode) -> None:
    async with fake_rig() as rig:
        await arm(rig)
        stage = OutputStage(rig.link, rig.bus, rig.clock, rig.link.config.output, mode=mode)
        assert stage.mode is mode
        with capture_logs() as logs:
            done = asyncio.create_task(stage.shutdown())
            await run_until(rig.clock, done.done)
        if mode is OutputMode.OFF:
            assert sent_overrides(rig) == [] and disarms(rig) == [] and rig.fake.armed
            (idle,) = events(logs, "output stopping: not engaged, nothing sent")
            assert idle["reason"] == "app shutdown" and idle["log_level"] == "info"
            assert stage.latched is False
        else:
            frames = rig.link.config.output.stop_neutral_frames
            assert sent_overrides(rig) == [NEUTRAL18] * frames
            assert len(disarms(rig)) == 1 and not rig.fake.armed and stage.latched is True


async def test_hold_back_sends_nothing_before_until_and_sends_at_until() -> None:
    async with fake_rig() as rig:
        await arm(rig)
        stage, task = start(rig, OutputConfig(rate_hz=10.0))
        await rig.clock.advance(0.05)
        # One second of keep-alives, to compare the held second with.
        frames0 = stage.frames
        await rig.clock.advance(1.0)
        cycles = stage.frames - frames0
        assert cycles == 10
        count = len(rig.fake.overrides)
        stage.hold_back(rig.clock.now() + 1.0)
        await rig.clock.advance(0.999)
        assert len(rig.fake.overrides) == count  # the autopilot keeps our last values
        assert stage.held_back == cycles and stage.frames == frames0 + cycles
        # Exactly at ``until`` the frame leaves again (``now < until`` holds back).
        stage.hold_back(rig.clock.now())
        rig.bus.publish(Topics.FUSED, FusedCommand(rig.clock.now(), sway=0.5))
        await rig.clock.advance(0.0)
        assert len(rig.fake.overrides) == count + 1
        assert rig.fake.overrides[-1].channels[5] == 1700
        task.cancel()
        await run_until(rig.clock, task.done)


@pytest.mark.parametrize(("age_past", "driven"), [(0.0, True), (1e-6, False)])
async def test_a_command_exactly_watchdog_s_old_still_drives(age_past: float, driven: bool) -> None:
    output = OutputConfig(watchdog_s=0.25)  # a power of two: now - stamp is exact
    async with fake_rig(VehicleConfig(output=output)) as rig:
        await arm(rig)
        stage, task = start(rig)
        await rig.clock.advance(0.1)
        now = rig.clock.now()
        stamp = now - 0.25 - age_past
        assert (now - stamp == 0.25) is (age_past == 0.0)
        rig.bus.publish(Topics.FUSED, FusedCommand(stamp, surge=-0.5))
        await rig.clock.advance(0.0)
        assert rig.fake.overrides[-1].channels[4] == (1300 if driven else 1500)
        assert (stage.last_drive_at == now) is driven
        task.cancel()
        await run_until(rig.clock, task.done)


async def test_a_command_stamped_in_the_future_is_not_driven() -> None:
    async with fake_rig() as rig:
        await arm(rig)
        stage, task = start(rig)
        await rig.clock.advance(0.1)
        rig.bus.publish(Topics.FUSED, FusedCommand(rig.clock.now() + 0.1, surge=1.0))
        await rig.clock.advance(0.0)
        assert rig.fake.overrides[-1].channels == NEUTRAL8 and stage.last_drive_at is None
        task.cancel()
        await run_until(rig.clock, task.done)


async def test_the_watchdog_trips_once_per_lost_command_and_not_without_one() -> None:
    async with fake_rig() as rig:
        await arm(rig)
        stage, task = start(rig)
        with capture_logs() as logs:
            await rig.clock.advance(1.0)  # no command ever: neutral keep-alive, no trip
            assert stage.watchdog_trips == 0 and stage.neutral_frames == stage.frames > 15
            await drive(rig, 0.5, heave=0.5)
            await rig.clock.advance(1.0)
            await drive(rig, 0.5, heave=0.5)
            await rig.clock.advance(1.0)
        assert stage.watchdog_trips == 2
        trips = events(logs, "no fresh command: neutral")
        assert len(trips) == 2
        assert all(e["deadline_s"] == 0.3 and e["log_level"] == "warning" for e in trips)
        task.cancel()
        await run_until(rig.clock, task.done)
