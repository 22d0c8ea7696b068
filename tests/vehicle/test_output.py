"""The output stage against the fake ArduSub: rate, mapping, watchdog, and every way it stops."""

from __future__ import annotations

import asyncio

import pytest

from rovapp.messages import FusedCommand, Topics
from rovapp.vehicle import OutputStage, VehicleConfig, VehicleLinkLostError
from rovapp.vehicle.config import DofOutputConfig, OutputConfig
from rovapp.vehicle.fakes import FakeArduSub
from rovapp.vehicle.output import RcOverrideWriter, command_to_channels, neutral_channels

from .conftest import Rig, fake_rig, run_until

NEUTRAL8 = (1500,) * 8


def test_channel_map_signs_and_untouched_channels() -> None:
    cfg = OutputConfig()
    ch = command_to_channels(FusedCommand(0.0, surge=0.5, sway=-0.25, heave=0.5, yaw=1.0), cfg)
    # ch5 forward, ch6 lateral, ch3 throttle (heave + = down -> below 1500), ch4 yaw
    assert (ch[4], ch[5], ch[2], ch[3]) == (1700, 1400, 1300, 1900)
    assert [ch[i] for i in (0, 1, 6, 7)] == [65535] * 4 and ch[8:] == [65535] * 10
    assert neutral_channels(cfg)[2:6] == [1500] * 4


def test_clamps_gain_span_and_nan() -> None:
    cfg = OutputConfig(
        surge=DofOutputConfig(channel=5, gain=2.0),
        yaw=DofOutputConfig(channel=4, span_us=100, reversed=True),
        pwm_max=1800,
    )
    ch = command_to_channels(FusedCommand(0.0, surge=0.75, sway=float("nan"), yaw=0.5), cfg)
    assert ch[4] == 1800  # 2 * 0.75 clamps to 1, then pwm_max
    assert ch[5] == 1500  # NaN never reaches a thruster
    assert ch[3] == 1450  # reversed, 100 µs span
    assert command_to_channels(FusedCommand(0.0, surge=-9.0), OutputConfig())[4] == 1100


@pytest.mark.parametrize("sign", [1, -1])
def test_pwm_min_and_pwm_max_both_bind_on_every_dof(sign: int) -> None:
    """A narrower PWM window than the 400 µs span: both ends clamp, on both stick directions.

    With the defaults (1100..1900 and a 400 µs span) the PWM clamps never bind, so a window of
    1200..1800 is the only way to see that neither end lets a full stick through.
    """
    cfg = OutputConfig(pwm_min=1200, pwm_max=1800)
    full = FusedCommand(0.0, surge=sign * 1.0, sway=sign * 1.0, heave=sign * 1.0, yaw=sign * 1.0)
    ch = command_to_channels(full, cfg)
    # heave + is down: ch3 goes the other way from the rest (ArduSub's throttle: > 1500 is up)
    high, low = (1800, 1200) if sign > 0 else (1200, 1800)
    assert (ch[4], ch[5], ch[3]) == (high,) * 3
    assert ch[2] == low
    # Inside the window the clamps leave the value alone (0.25 · 400 µs = 100 µs).
    quarter = command_to_channels(FusedCommand(0.0, surge=sign * 0.25), cfg)
    assert quarter[4] == 1500 + sign * 100
    # The window edges themselves are reachable, not one µs short.
    edge = OutputConfig(pwm_min=1300, pwm_max=1700)
    assert command_to_channels(FusedCommand(0.0, surge=sign * 0.5), edge)[4] == 1500 + sign * 200


def test_pwm_clamps_hold_for_a_reversed_dof() -> None:
    cfg = OutputConfig(
        pwm_min=1250,
        pwm_max=1750,
        yaw=DofOutputConfig(channel=4, gain=2.0, reversed=True),
    )
    assert command_to_channels(FusedCommand(0.0, yaw=1.0), cfg)[3] == 1250  # reversed: low side
    assert command_to_channels(FusedCommand(0.0, yaw=-1.0), cfg)[3] == 1750
    assert command_to_channels(FusedCommand(0.0, yaw=0.25), cfg)[3] == 1300  # 2 · 0.25, flipped


async def test_the_pwm_window_holds_on_the_wire() -> None:
    """RC_CHANNELS_OVERRIDE frames the fake autopilot received stay inside pwm_min..pwm_max."""
    output = OutputConfig(pwm_min=1200, pwm_max=1800)
    async with fake_rig(VehicleConfig(output=output)) as rig:
        await arm(rig)
        _, task = start(rig)
        await rig.clock.advance(0.0)
        await drive(rig, 0.5, surge=-1.0, sway=1.0, heave=-1.0, yaw=-1.0)
        # ch3 throttle (heave -1 = up: high), ch4 yaw, ch5 forward, ch6 lateral
        assert rig.fake.overrides[-1].channels[2:6] == (1800, 1200, 1200, 1800)
        await drive(rig, 0.5, surge=1.0, sway=-1.0, heave=1.0, yaw=1.0)
        assert rig.fake.overrides[-1].channels[2:6] == (1200, 1800, 1800, 1200)
        sent = [v for o in rig.fake.overrides for v in o.channels[2:6]]
        assert min(sent) == 1200 and max(sent) == 1800
        task.cancel()
        await run_until(rig.clock, task.done)


def test_duplicate_channels_are_a_config_error() -> None:
    with pytest.raises(ValueError, match="own channel"):
        OutputConfig(sway=DofOutputConfig(channel=5))


@pytest.mark.parametrize(
    ("cmd", "servos"),
    [
        # rows of the contract's "RC_CHANNELS_OVERRIDE -> SERVO_OUTPUT_RAW" table (armed MANUAL)
        (FusedCommand(0.0, surge=0.25), [1400, 1400, 1600, 1600, 1500, 1500]),  # ch5=1600
        (FusedCommand(0.0, sway=0.25), [1600, 1400, 1600, 1400, 1500, 1500]),  # ch6=1600
        (FusedCommand(0.0, yaw=-0.25), [1400, 1600, 1600, 1400, 1500, 1500]),  # ch4=1400
        (FusedCommand(0.0, heave=-0.25), [1500, 1500, 1500, 1500, 1400, 1400]),  # ch3=1600
        (FusedCommand(0.0, surge=0.5, sway=0.5), [1500, 1100, 1900, 1500, 1500, 1500]),
        (
            FusedCommand(0.0, surge=0.25, heave=-0.25, yaw=0.25),
            [1500, 1300, 1500, 1700, 1400, 1400],
        ),
    ],
)
def test_mapping_reproduces_the_contract_mixing_rows(cmd: FusedCommand, servos: list[int]) -> None:
    fake = FakeArduSub(armed=True)
    fake.rc = list(command_to_channels(cmd, OutputConfig())[:8])
    fake.rc = [1500 if v == 65535 else v for v in fake.rc]
    assert fake.servos() == servos


async def arm(rig: Rig) -> None:
    await run_until(rig.clock, lambda: rig.link.link_up)
    task = asyncio.create_task(rig.link.arm())
    await run_until(rig.clock, task.done)
    task.result()


def start(rig: Rig, config: OutputConfig | None = None) -> tuple[OutputStage, asyncio.Task[None]]:
    stage = OutputStage(rig.link, rig.bus, rig.clock, config or rig.link.config.output)
    task = asyncio.create_task(stage.run(), name="test.output")
    rig.tasks.append(task)
    return stage, task


async def drive(rig: Rig, seconds: float, **dofs: float) -> None:
    """Publish a fresh command every 50 ms for ``seconds``."""
    end = rig.clock.now() + seconds
    while rig.clock.now() < end - 1e-9:
        rig.bus.publish(Topics.FUSED, FusedCommand(rig.clock.now(), **dofs))
        await rig.clock.advance(0.05)


async def test_each_command_leaves_at_once_from_the_gcs_id() -> None:
    async with fake_rig() as rig:
        await arm(rig)
        # Keep-alive every 0.1 s: slower than the 20 Hz commands, so every frame is a command's.
        stage, task = start(rig, rig.link.config.output.model_copy(update={"rate_hz": 10.0}))
        await rig.clock.advance(0.0)
        t0 = rig.clock.now()
        first = stage.frames
        await drive(rig, 2.0, surge=0.5, yaw=-0.25)
        window = [o for o in rig.fake.overrides if t0 + 0.525 <= o.stamp < t0 + 1.525]
        assert len(window) == 20  # one frame per command
        # Sent in the instant the command was published (commands are on the 50 ms grid).
        assert all(abs(o.stamp - t0 - round((o.stamp - t0) / 0.05) * 0.05) < 1e-9 for o in window)
        assert stage.command_frames == stage.frames - first == 40
        assert {o.source for o in window} == {(255, 191)}
        assert {o.channels for o in window} == {(1500, 1500, 1500, 1400, 1700, 1500, 1500, 1500)}
        assert rig.fake.servos()[0] == 1200 and rig.fake.ignored_overrides == 0
        task.cancel()
        await run_until(rig.clock, task.done)


async def test_keep_alive_at_rate_hz_while_no_command_arrives() -> None:
    async with fake_rig() as rig:
        await arm(rig)
        stage, task = start(rig)  # rate_hz 20, watchdog 0.3 s
        await rig.clock.advance(0.0)
        rig.bus.publish(Topics.FUSED, FusedCommand(rig.clock.now(), surge=0.5))
        t0 = rig.clock.now()
        await rig.clock.advance(2.0)
        window = [o for o in rig.fake.overrides if t0 + 0.525 <= o.stamp < t0 + 1.525]
        assert len(window) == 20  # 20 Hz keep-alive
        assert {o.channels for o in window} == {NEUTRAL8}  # the command went stale at 0.3 s
        assert stage.command_frames == 1 and stage.watchdog_trips == 1
        task.cancel()
        await run_until(rig.clock, task.done)


async def test_watchdog_sends_neutral_within_the_deadline() -> None:
    async with fake_rig() as rig:
        await arm(rig)
        stage, task = start(rig)
        await drive(rig, 1.0, surge=1.0)
        last_cmd = rig.clock.now() - 0.05
        await rig.clock.advance(1.0)  # the arbiter has died
        first_neutral = next(
            o.stamp for o in rig.fake.overrides if o.stamp > last_cmd and o.channels == NEUTRAL8
        )
        cfg = rig.link.config.output
        assert first_neutral - last_cmd <= cfg.watchdog_s + 1.0 / cfg.rate_hz + 1e-9
        assert rig.fake.overrides[-1].channels == NEUTRAL8
        assert stage.watchdog_trips == 1 and rig.fake.armed  # neutral, not a stop
        # A fresh command resumes driving.
        await drive(rig, 0.3, surge=1.0)
        assert rig.fake.overrides[-1].channels[4] == 1900
        task.cancel()
        await run_until(rig.clock, task.done)


async def stop_and_check(rig: Rig, task: asyncio.Task[None], *, disarmed: bool = True) -> None:
    await run_until(rig.clock, task.done)
    assert rig.fake.overrides[-1].channels == NEUTRAL8
    last_drive = max(
        (i for i, o in enumerate(rig.fake.overrides) if o.channels != NEUTRAL8), default=-1
    )
    # Neutral frames came after the last driving frame, and the disarm after those.
    assert len(rig.fake.overrides) - last_drive - 1 >= rig.link.config.output.stop_neutral_frames
    if disarmed:
        assert not rig.fake.armed
        disarm_t = rig.fake.arm_changes[-1][0]
        assert disarm_t >= rig.fake.overrides[-1].stamp


async def test_cancel_while_driving_goes_neutral_then_disarms() -> None:
    async with fake_rig() as rig:
        await arm(rig)
        stage, task = start(rig)
        await drive(rig, 1.0, surge=0.8, heave=0.5)
        task.cancel()
        await stop_and_check(rig, task)
        assert stage.stopped_because == "cancelled"
        with pytest.raises(asyncio.CancelledError):
            task.result()


async def test_cancel_before_the_first_cycle_and_before_any_heartbeat() -> None:
    fake = FakeArduSub(silent=True)
    async with fake_rig(fake=fake) as rig:
        stage, task = start(rig)
        task.cancel()  # cancelled before it ever ran
        await run_until(rig.clock, task.done)
        assert rig.fake.overrides == []  # never started: nothing was sent, nothing to undo
        stage2, task2 = start(rig)
        await rig.clock.advance(0.5)
        task2.cancel()
        await run_until(rig.clock, task2.done)
        assert rig.fake.overrides and all(o.channels == NEUTRAL8 for o in rig.fake.overrides)
        assert stage2.stopped_because == "cancelled"
        assert not any(cmd == 400 for _, cmd, _ in rig.fake.commands)  # no autopilot seen
        assert stage.frames == 0


async def test_second_cancel_during_the_stop_still_left_neutral() -> None:
    async with fake_rig() as rig:
        await arm(rig)
        _, task = start(rig)
        await drive(rig, 0.5, sway=1.0)
        task.cancel()
        await asyncio.sleep(0)  # let the stop sequence send its first neutral frame
        task.cancel()  # impatient supervisor
        await run_until(rig.clock, task.done)
        assert rig.fake.overrides[-1].channels == NEUTRAL8


async def test_request_stop_neutral_then_disarm() -> None:
    async with fake_rig() as rig:
        await arm(rig)
        stage, task = start(rig)
        await drive(rig, 0.5, yaw=0.5)
        stage.request_stop()
        await stop_and_check(rig, task)
        assert task.exception() is None and stage.stopped_because == "stop requested"


class FailingWriter(RcOverrideWriter):
    """A writer whose command path breaks after a few frames (a bug in the mapping, say)."""

    def __init__(self, *args: object, fail_after: int) -> None:
        super().__init__(*args)  # type: ignore[arg-type]
        self.fail_after = fail_after

    async def write(self, cmd: FusedCommand) -> None:
        self.fail_after -= 1
        if self.fail_after < 0:
            raise RuntimeError("mapping bug")
        await super().write(cmd)


async def test_crash_in_the_loop_goes_neutral_then_disarms() -> None:
    async with fake_rig() as rig:
        await arm(rig)
        cfg = rig.link.config.output
        stage = OutputStage(
            rig.link, rig.bus, rig.clock, cfg, writer=FailingWriter(rig.link, cfg, fail_after=5)
        )
        task = asyncio.create_task(stage.run())
        rig.tasks.append(task)
        await drive(rig, 1.0, surge=0.6)
        await stop_and_check(rig, task)
        assert isinstance(task.exception(), RuntimeError)
        assert stage.stopped_because is not None and "mapping bug" in stage.stopped_because


async def test_autopilot_heartbeat_loss_goes_neutral_disarms_and_raises() -> None:
    async with fake_rig() as rig:
        await arm(rig)
        stage, task = start(rig)
        await drive(rig, 0.5, surge=0.7)
        rig.fake.silent = True  # nothing comes back from the vehicle any more
        cut = rig.clock.now()
        await drive(rig, 5.0, surge=0.7)  # the arbiter keeps commanding
        assert task.done()
        assert isinstance(task.exception(), VehicleLinkLostError)
        await stop_and_check(rig, task)
        lost_at = rig.fake.overrides[-1].stamp
        assert lost_at - cut <= rig.link.config.heartbeat_timeout_s + 1.0 + 0.5
        assert stage.stopped_because == "autopilot heartbeat lost"


async def test_disarm_rejected_falls_back_to_force() -> None:
    # Not a contract case (ArduSub accepted every disarm); the fallback must still work.
    config = VehicleConfig(streams={})
    async with fake_rig(config) as rig:
        await arm(rig)
        stage, task = start(rig)
        await drive(rig, 0.2, surge=0.1)
        stage.request_stop()
        await stop_and_check(rig, task)
        forces = [p[1] for _, cmd, p in rig.fake.commands if cmd == 400 and p[0] == 0.0]
        assert forces == [0.0]  # accepted at once: no force needed
