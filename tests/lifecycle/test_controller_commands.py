"""The lifecycle's operator commands without the simulator (room ``lifecycle``).

A :class:`LifecycleController` on the fake autopilot (bytes over an in-memory link, virtual
time), the real output stage and mission, no safety supervisor: what each command leaves
behind that an operator or the vehicle notices — the state and its reason, the output
stage's mode, who holds the mission, the autopilot's arming, the snapshot ``rovapp status``
prints. Fast where the lockstep runs take seconds: these are the room's cheap kills.
"""

from __future__ import annotations

import asyncio
import itertools
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from dataclasses import dataclass

import structlog
from structlog.testing import capture_logs

from rovapp.lifecycle.config import TakeoverConfig
from rovapp.lifecycle.controller import LifecycleController
from rovapp.messages import (
    DepthReading,
    FusedCommand,
    HeadingReading,
    MavlinkTelemetry,
    RangeReading,
    SonarScan,
    Topics,
)
from rovapp.mission import Mission, MissionConfig
from rovapp.safety.config import SafetyConfig
from rovapp.safety.gate import SafetyGate
from rovapp.safety.supervisor import SafetySupervisor
from rovapp.testing import advance_until
from rovapp.vehicle.fakes import FakeArduSub
from rovapp.vehicle.output import OutputMode, OutputStage, RcOverrideWriter, driven_channels
from tests.navigation.test_mission import Rig as MissionRig
from tests.vehicle.conftest import Rig, fake_rig


class Control:
    """The control loop's part the lifecycle calls: the mission, restart, reset."""

    def __init__(self, mission: Mission) -> None:
        self.mission = mission
        self.restarts = 0
        self.resets = 0

    def restart(self) -> None:
        self.restarts += 1
        self.mission.restart()

    def reset_behaviours(self) -> None:
        self.resets += 1


@dataclass
class Service:
    rig: Rig
    output: OutputStage
    ctl: LifecycleController
    control: Control
    built_at: float

    @property
    def mission(self) -> Mission:
        return self.control.mission

    def sensors(self) -> None:
        """Fresh readings of every sensor START checks (no supervisor: topic ages)."""
        bus, now = self.rig.bus, self.rig.clock.now()
        bus.publish(Topics.PING1D, RangeReading(now, 1.0, 1.0))
        bus.publish(Topics.SONAR, SonarScan(now, (180.0,), (1.0,), (1.0,), "t"))
        bus.publish(Topics.HEADING, HeadingReading(now, 90.0, "t"))
        bus.publish(Topics.DEPTH, DepthReading(now, 1.0, 0.0, 20.0, "t"))

    async def submit(self, command: str):
        task = asyncio.create_task(self.ctl.submit(command, "test"))
        await advance_until(self.rig.clock, task.done)
        return task.result()


@asynccontextmanager
async def service(
    abort: str = "surface",
    *,
    start: str = "operator",
    flight_mode: str | None = None,
    fake: FakeArduSub | None = None,
    takeover: TakeoverConfig | None = None,
    log: object = None,
    safety: SafetyConfig | None = None,
    plan: MissionConfig | None = None,
) -> AsyncIterator[Service]:
    async with fake_rig(fake=fake) as rig:
        await advance_until(rig.clock, lambda: rig.link.link_up)
        cfg = rig.link.config.output
        mode = OutputMode.OFF if start == "operator" else OutputMode.DRIVE
        output = OutputStage(rig.link, rig.bus, rig.clock, cfg, mode=mode)
        rig.tasks.append(asyncio.create_task(output.run(), name="test.output"))
        control = Control(Mission(plan or MissionConfig(), rig.bus))
        writer = output.writer
        assert isinstance(writer, RcOverrideWriter)
        supervisor = None
        if safety is not None:  # as rovapp.compose: the gate wraps the output's writer
            gate = SafetyGate(writer, safety.surface_heave)
            output.writer = gate
            supervisor = SafetySupervisor(
                safety,
                rig.bus,
                rig.clock,
                gate=gate,
                output=output,
                link=rig.link,
                mission=control.mission,
                flight_mode=flight_mode,
            )
        ctl = LifecycleController(
            rig.bus,
            rig.clock,
            link=rig.link,
            output=output,
            control=control,
            supervisor=supervisor,
            start=start,  # type: ignore[arg-type]
            abort=abort,  # type: ignore[arg-type]
            flight_mode=flight_mode,
            takeover=takeover or TakeoverConfig(),
            channels=driven_channels(cfg),
            log=log,
        )
        # As rovapp.compose wires them: every frame sent is the pilot watch's reference.
        writer.listener = lambda values: ctl.watch.sent(values, rig.clock.now())
        yield Service(rig, output, ctl, control, rig.clock.now())


async def test_start_pause_resume_hold_and_release_the_mission_as_the_operator() -> None:
    async with service() as s:
        assert s.mission.held and s.mission.holders == frozenset({"operator"})  # before START
        assert s.ctl.since == s.built_at > 0.0
        s.sensors()
        answer = await s.submit("start")
        assert answer.accepted and answer.state == "running", answer.reasons
        assert s.rig.fake.armed and s.output.mode is OutputMode.DRIVE
        assert not s.mission.held and s.control.restarts == 1
        assert (s.ctl.state.value, s.ctl.reason) == ("running", "START by test")

        answer = await s.submit("pause")
        assert answer.accepted and answer.state == "paused"
        assert s.output.mode is OutputMode.NEUTRAL and s.rig.fake.armed
        assert s.mission.held and s.mission.holders == frozenset({"operator"})
        snap = s.ctl.snapshot()
        assert (snap["state"], snap["reason"]) == ("paused", "PAUSE by test")
        assert snap["allowed"] == ["abort", "pilot", "resume", "stop"]
        assert snap["engaged"] is True and snap["output"] == "neutral"

        answer = await s.submit("resume")
        assert answer.accepted and answer.state == "running"
        assert s.output.mode is OutputMode.DRIVE and not s.mission.held
        assert (s.ctl.state.value, s.ctl.reason) == ("running", "RESUME by test")
        assert s.control.resets == 0  # only a RESUME after the pilot resets the behaviours


async def test_resume_after_the_pilot_checks_like_start_and_takes_the_vehicle_back() -> None:
    async with service() as s:
        s.sensors()
        assert (await s.submit("start")).accepted
        assert (await s.submit("pilot")).accepted
        assert s.ctl.state.value == "pilot" and s.output.mode is OutputMode.OFF
        assert s.ctl.pilot == "operator (test)" and s.mission.holders == frozenset({"operator"})
        s.sensors()
        await s.rig.clock.advance(3.0)  # the sensors' readings are now 3 s old
        answer = await s.submit("resume")
        assert not answer.accepted and answer.state == "pilot"
        assert answer.reasons == (
            "sensor sensors.ping1d: stale (last reading 3.0 s ago)",
            "sensor sensors.sonar: stale (last reading 3.0 s ago)",
            "sensor sensors.heading: stale (last reading 3.0 s ago)",
            "sensor sensors.depth: stale (last reading 3.0 s ago)",
        )
        assert s.output.mode is OutputMode.OFF and s.mission.held and s.control.resets == 0
        s.sensors()
        answer = await s.submit("resume")
        assert answer.accepted and answer.state == "running"
        assert s.output.mode is OutputMode.DRIVE and not s.mission.held
        assert s.ctl.pilot == "" and s.ctl.snapshot()["pilot"] == ""
        assert s.control.resets == 1 and s.control.restarts == 1  # the mission goes on


async def test_the_snapshot_names_everything_rovapp_status_shows() -> None:
    async with service() as s:
        snap = s.ctl.snapshot()
        assert snap == {
            "state": "idle",
            "since": s.ctl.since,
            "reason": "service started: waiting for an operator START",
            "engaged": False,
            "output": "off",
            "frames_sent": 0,
            "start_policy": "operator",
            "allowed": ["start", "stop"],
            "last_command": "",
            "pilot": "",
            "takeover": {
                "samples": 0,
                "pilot_samples": 0,
                "neutral_interference": 0,
                "lapsed": 0,
                "held_back_frames": 0,
            },
        }


async def test_unknown_and_disallowed_commands_are_refused_with_what_is_allowed() -> None:
    async with service() as s:
        answer = await s.submit("launch")
        assert not answer.accepted and answer.reasons == (
            "unknown command (allowed: start, pause, resume, abort, stop, pilot)",
        )
        answer = await s.submit(" PAUSE ")  # case and spaces do not matter: a known command
        assert not answer.accepted and answer.command == "pause" and answer.state == "idle"
        assert answer.reasons == ("not allowed in state idle (allowed: start, stop)",)
        assert s.ctl.last_command == "pause refused (test)"
        assert s.ctl.answers[-1] is answer


async def test_abort_with_surface_keeps_driving_with_disarm_stops_at_once() -> None:
    async with service(abort="surface") as s:
        s.sensors()
        assert (await s.submit("start")).accepted
        answer = await s.submit("abort")
        assert answer.accepted and answer.state == "aborted"
        assert s.ctl.reason == "ABORT by test: surfacing"
        assert s.output.mode is OutputMode.DRIVE and s.rig.fake.armed  # the behaviours surface
        assert s.mission.aborted and not s.mission.held
    async with service(abort="disarm") as s:
        s.sensors()
        assert (await s.submit("start")).accepted
        answer = await s.submit("abort")
        assert answer.accepted and s.ctl.reason == "ABORT by test: neutral, disarmed"
        assert s.output.mode is OutputMode.OFF and not s.rig.fake.armed
        assert s.mission.aborted


async def test_stop_disarms_and_holds_and_from_idle_sends_no_frame() -> None:
    async with service() as s:
        overrides = len(s.rig.fake.overrides)
        answer = await s.submit("stop")  # idle: a disarm only, nothing on the pilot's channels
        assert answer.accepted and answer.state == "idle" and s.ctl.reason == "STOP by test"
        assert len(s.rig.fake.overrides) == overrides and s.output.releases == 0
        assert not s.output.latched
        s.sensors()
        assert (await s.submit("start")).accepted
        answer = await s.submit("stop")
        assert answer.accepted and answer.state == "idle"
        assert s.output.mode is OutputMode.OFF and not s.rig.fake.armed
        assert s.mission.held and s.mission.holders == frozenset({"operator"})


async def test_stop_after_the_pilot_forgets_the_pilot() -> None:
    async with service() as s:
        s.sensors()
        assert (await s.submit("start")).accepted
        assert (await s.submit("pilot")).accepted
        snap = s.ctl.snapshot()
        assert snap["pilot"] == "operator (test)"
        assert snap["frames_sent"] == s.output.frames + 1  # the release counts once
        assert s.output.releases == 1 and s.output.frames > 0
        assert (await s.submit("stop")).accepted
        assert s.ctl.pilot == "" and s.ctl.snapshot()["pilot"] == ""


@asynccontextmanager
async def running(abort: str = "surface", **kw: object) -> AsyncIterator[Service]:
    """A started service with its watch loop running."""
    async with service(abort, **kw) as s:  # type: ignore[arg-type]
        ready = asyncio.Event()
        s.rig.tasks.append(asyncio.create_task(s.ctl.run(ready), name="test.lifecycle"))
        await advance_until(s.rig.clock, ready.is_set)
        s.sensors()
        assert (await s.submit("start")).accepted
        yield s


async def test_a_disarm_by_someone_else_is_the_pilots_after_half_a_second() -> None:
    async with running() as s:
        s.rig.fake.armed = False  # the pilot's GCS disarmed it
        await advance_until(s.rig.clock, lambda: not s.rig.link.autopilot.armed, step=0.01)
        seen = s.rig.clock.now()
        with capture_logs() as logs:
            await advance_until(s.rig.clock, lambda: s.ctl.state.value != "running", step=0.01)
        (line,) = [e for e in logs if e["event"] == "disarmed by someone else: rovapp stays idle"]
        assert (line["mode"], line["log_level"]) == ("MANUAL", "warning")
        assert s.mission.held
        assert s.rig.clock.now() - seen >= 0.5  # a reboot sign may still come
        assert s.ctl.state.value == "idle" and s.ctl.pilot == "disarm"
        assert s.ctl.reason == "disarmed by the pilot (mode MANUAL); no re-arm"
        assert s.output.mode is OutputMode.OFF and s.mission.holders == frozenset({"operator"})
        assert [d for _, d in s.ctl.takeovers] == ["disarm"]
        assert not s.rig.fake.armed  # and rovapp does not re-arm
        await s.rig.clock.advance(2.0)
        assert not s.rig.fake.armed and s.ctl.state.value == "idle"


async def test_a_mode_change_rovapp_did_not_ask_for_is_a_takeover() -> None:
    async with running() as s:
        s.rig.fake.custom_mode = 0  # STABILIZE, still armed
        await advance_until(s.rig.clock, lambda: s.ctl.state.value != "running")
        assert s.ctl.state.value == "pilot"
        assert s.ctl.pilot == "mode STABILIZE (rovapp set MANUAL)"
        assert s.output.mode is OutputMode.OFF and s.rig.fake.armed  # neither disarm nor mode


async def test_the_end_of_an_aborted_mission_disarms_and_says_why() -> None:
    async with running() as s:
        s.mission.step(s.rig.clock.now())  # the control loop steps the mission
        await s.rig.clock.advance(0.5)
        assert (await s.submit("abort")).accepted
        s.mission.step(s.rig.clock.now())
        assert s.mission.phase.value == "surface" and not s.mission.finished
        s.rig.bus.publish(Topics.DEPTH, DepthReading(s.rig.clock.now(), 0.05, 0.0, 20.0, "t"))
        s.mission.step(s.rig.clock.now())  # surfaced: the mission finishes
        assert s.mission.finished
        await advance_until(s.rig.clock, lambda: s.output.mode is OutputMode.OFF)
        await advance_until(s.rig.clock, lambda: not s.rig.fake.armed)
        assert s.ctl.state.value == "aborted" and s.ctl.reason == "operator ABORT (test)"


def _rc(s: Service, **channels: int) -> None:
    fields = {f"chan{c}_raw": 1500.0 for c in range(1, 9)}
    fields |= {f"chan{name[2:]}_raw": float(v) for name, v in channels.items()}
    s.rig.bus.publish(Topics.TELEMETRY, MavlinkTelemetry(s.rig.clock.now(), "RC_CHANNELS", fields))


async def test_a_pilots_stick_in_rc_channels_makes_rovapp_yield() -> None:
    async with running() as s:
        await s.rig.clock.advance(0.5)  # rovapp's frames (neutral: no command) are known
        _rc(s)  # rovapp's own values: nothing
        assert s.ctl.watch.samples == 1 and s.ctl.watch.pilot_samples == 0
        _rc(s, ch5=1700)  # a pilot's forward push: held back, waiting for confirmation
        assert s.output.mode is OutputMode.DRIVE and s.ctl.state.value == "running"
        held = s.output.held_back
        await s.rig.clock.advance(0.2)  # within confirm_window_s (0.25 s): rovapp stays quiet
        assert s.output.held_back > held
        _rc(s, ch5=1700)
        await s.rig.clock.advance(0.0)
        assert s.ctl.judge_errors == 0
        assert s.ctl.state.value == "pilot" and s.ctl.pilot == "rc_channels ch5=1700"
        assert s.output.mode is OutputMode.OFF and s.rig.fake.armed
        assert s.ctl.snapshot()["takeover"]["pilot_samples"] == 2  # type: ignore[index]
        assert [d for _, d in s.ctl.takeovers] == ["rc_channels ch5=1700"]


async def test_rc_channels_are_not_judged_with_the_watch_off_or_while_not_engaged() -> None:
    async with running(takeover=TakeoverConfig(enabled=False)) as s:
        await s.rig.clock.advance(0.5)
        for _ in range(3):
            _rc(s, ch5=1700)
            await s.rig.clock.advance(0.05)
        assert s.ctl.state.value == "running" and s.ctl.watch.samples == 0
    for command in ("stop", "pilot"):  # off latched (after a stop) and off unlatched
        async with running() as s:
            await s.rig.clock.advance(0.5)
            assert (await s.submit(command)).accepted
            for _ in range(3):
                _rc(s, ch5=1700)
                await s.rig.clock.advance(0.05)
            assert s.ctl.watch.samples == 0 and s.ctl.watch.pilot_samples == 0
    async with running() as s:
        await s.rig.clock.advance(0.5)
        status = MavlinkTelemetry(s.rig.clock.now(), "SYS_STATUS", {"load": 100.0})
        s.rig.bus.publish(Topics.TELEMETRY, status)  # not RC_CHANNELS: not a sample
        assert s.ctl.watch.samples == 0


async def test_rc_channels_during_a_command_are_not_judged() -> None:
    async with service() as s:
        ready = asyncio.Event()
        s.rig.tasks.append(asyncio.create_task(s.ctl.run(ready), name="test.lifecycle"))
        await advance_until(s.rig.clock, ready.is_set)
        s.sensors()
        task = asyncio.create_task(s.ctl.submit("start", "test"))
        await advance_until(s.rig.clock, lambda: s.output.mode is OutputMode.NEUTRAL)
        for _ in range(3):  # while START takes the vehicle: its own frames, not the pilot's
            _rc(s, ch5=1700)
            await s.rig.clock.advance(0.05)
        await advance_until(s.rig.clock, task.done)
        assert task.result().accepted
        await s.rig.clock.advance(0.5)
        assert s.ctl.state.value == "running" and s.ctl.watch.pilot_samples == 0


async def test_the_status_goes_out_on_every_change_and_once_a_second() -> None:
    async with service() as s:
        statuses = s.rig.bus.queue(Topics.LIFECYCLE, "test", maxsize=1000)
        answers = s.rig.bus.queue(Topics.COMMANDS, "test", maxsize=100)
        ready = asyncio.Event()
        s.rig.tasks.append(asyncio.create_task(s.ctl.run(ready), name="test.lifecycle"))
        await advance_until(s.rig.clock, ready.is_set)
        await s.rig.clock.advance(3.05)
        stamps = []
        while (status := statuses.poll()) is not None:
            stamps.append(status.stamp)
            last = status
        assert len(stamps) == 4  # the one at start, then one a second
        gaps = [round(b - a, 6) for a, b in itertools.pairwise(stamps)]
        assert 1.0 <= gaps[0] < 1.1 and gaps[1:] == [1.0, 1.0]  # on the 0.1 s tick grid
        assert (last.state, last.engaged, last.start_policy) == ("idle", False, "operator")
        s.sensors()
        await s.submit("start")
        answer = answers.poll()
        assert answer is not None and answer.command == "start" and answer.accepted
        published = []
        while (status := statuses.poll()) is not None:
            published.append(status)
        assert published[-1].state == "running" and published[-1].engaged
        assert published[-1].reason == "START by test"
        assert published[-1].last_command == "start accepted (test)"


async def test_a_refused_arm_hands_back_at_once_and_says_why() -> None:
    async with service(fake=FakeArduSub(boot_refuse_arm_s=1000.0)) as s:
        s.sensors()
        answer = await s.submit("start")
        assert not answer.accepted and answer.state == "idle" and answer.reasons
        assert "arm" in answer.reasons[0].lower()
        assert s.output.mode is OutputMode.OFF and not s.rig.fake.armed
        assert s.mission.holders == frozenset({"operator"})


async def test_start_sets_the_configured_flight_mode_and_watches_for_a_change() -> None:
    async with running(flight_mode="STABILIZE") as s:
        assert s.rig.fake.custom_mode == 0 and s.rig.fake.armed
        s.rig.fake.custom_mode = 19  # MANUAL, set by someone else
        await advance_until(s.rig.clock, lambda: s.ctl.state.value != "running")
        assert s.ctl.pilot == "mode MANUAL (rovapp set STABILIZE)"


async def test_start_immediate_runs_from_the_start_and_ends_with_the_mission() -> None:
    async with service(start="immediate") as s:
        assert s.ctl.state.value == "running" and not s.mission.held
        assert s.ctl.reason == "start = immediate: running from the start"
        ready = asyncio.Event()
        s.rig.tasks.append(asyncio.create_task(s.ctl.run(ready), name="test.lifecycle"))
        await advance_until(s.rig.clock, ready.is_set)
        first = s.ctl.answers[0]
        assert (first.command, first.who, first.accepted) == (
            "start",
            "config (start = immediate)",
            True,
        )
        s.mission.abort(s.rig.clock.now(), "mission timeout")
        s.rig.bus.publish(Topics.DEPTH, DepthReading(s.rig.clock.now(), 0.05, 0.0, 20.0, "t"))
        s.mission.step(s.rig.clock.now())
        await advance_until(s.rig.clock, lambda: s.ctl.state.value != "running")
        assert s.ctl.state.value == "aborted" and s.ctl.reason == "mission timeout"
        assert s.output.mode is OutputMode.DRIVE  # the app's shutdown stops and disarms


async def test_without_a_supervisor_a_heartbeat_gap_then_a_disarm_is_a_failsafe() -> None:
    async with running() as s:
        await s.rig.clock.advance(0.5)
        s.rig.fake.silent = True  # the autopilot reboots: no HEARTBEAT for 2 s ...
        s.rig.fake.armed = False
        await s.rig.clock.advance(2.0)
        s.rig.fake.silent = False  # ... and comes back disarmed
        await advance_until(s.rig.clock, lambda: s.ctl.state.value != "running", step=0.01)
        assert s.ctl.state.value == "failsafe"
        assert s.ctl.reason.startswith("autopilot rebooted (heartbeat gap ")
        assert s.output.mode is OutputMode.OFF and s.ctl.pilot == ""


async def test_a_heartbeat_gap_while_armed_as_rovapp_left_it_is_forgotten() -> None:
    async with running() as s:
        last = s.rig.link.autopilot.stamp
        await advance_until(s.rig.clock, lambda: s.rig.link.autopilot.stamp != last, step=0.01)
        s.rig.fake.silent = True  # a tether hiccup: one HEARTBEAT (1 Hz) lost, a 2 s gap ...
        await s.rig.clock.advance(1.1)
        s.rig.fake.silent = False  # ... shorter than the link timeout; still armed, same mode
        await s.rig.clock.advance(2.0)
        assert s.ctl.state.value == "running"
        s.rig.fake.armed = False  # later the pilot disarms: theirs, not a reboot
        await advance_until(s.rig.clock, lambda: s.ctl.state.value != "running", step=0.01)
        assert s.ctl.state.value == "idle" and s.ctl.pilot == "disarm"


async def test_without_a_supervisor_a_disarm_after_a_reboot_sign_is_a_failsafe() -> None:
    async with running() as s:
        await s.rig.clock.advance(0.5)
        s.rig.fake.armed = False  # the autopilot rebooted: it comes back disarmed ...
        await advance_until(s.rig.clock, lambda: not s.rig.link.autopilot.armed, step=0.01)
        now = s.rig.clock.now()
        for boot_ms in (60_000.0, 1_000.0):  # ... with its boot clock gone back
            attitude = MavlinkTelemetry(now, "ATTITUDE", {"time_boot_ms": boot_ms})
            s.rig.bus.publish(Topics.TELEMETRY, attitude)
        await advance_until(s.rig.clock, lambda: s.ctl.state.value != "running", step=0.01)
        assert s.rig.clock.now() - now < 0.5  # not the pilot's disarm: no grace to wait
        assert s.ctl.state.value == "failsafe"
        assert s.ctl.reason == "autopilot rebooted (boot time went back)"
        assert s.output.mode is OutputMode.OFF and s.ctl.pilot == ""
        answer = await s.submit("start")
        assert not answer.accepted and answer.reasons == (
            "not allowed in state failsafe (allowed: pilot, stop);"
            " autopilot rebooted (boot time went back); STOP clears it",
        )


async def test_a_sample_the_watch_cannot_judge_is_counted_and_breaks_nothing() -> None:
    async with running() as s:
        await s.rig.clock.advance(0.5)
        bad = MavlinkTelemetry(s.rig.clock.now(), "RC_CHANNELS", {"chan5_raw": "x"})  # type: ignore[dict-item]
        with capture_logs() as logs:
            s.rig.bus.publish(Topics.TELEMETRY, bad)  # raises inside the watch: caught
            s.rig.bus.publish(Topics.TELEMETRY, bad)
        assert s.ctl.judge_errors == 2 and s.ctl.state.value == "running"
        failed = [e for e in logs if e["event"] == "takeover watch failed on a sample"]
        assert len(failed) == 2 and failed[0]["log_level"] == "error"
        _rc(s, ch5=1700)
        await s.rig.clock.advance(0.05)
        _rc(s, ch5=1700)
        await s.rig.clock.advance(0.0)
        assert s.ctl.state.value == "pilot"  # the watch still works


async def test_start_with_a_stale_sensor_is_refused_and_takes_nothing() -> None:
    async with service() as s:
        answer = await s.submit("start")  # no sensor ever heard
        assert not answer.accepted and answer.state == "idle"
        assert answer.reasons[0] == "sensor sensors.ping1d: stale (never heard)"
        assert not s.rig.fake.armed and s.output.mode is OutputMode.OFF
        assert s.control.restarts == 0 and s.mission.held


async def test_start_immediate_watches_the_configured_flight_mode_from_the_start() -> None:
    async with service(start="immediate", flight_mode="MANUAL") as s:
        arm = asyncio.create_task(s.rig.link.arm())  # the app armed before the lifecycle ran
        await advance_until(s.rig.clock, arm.done)
        ready = asyncio.Event()
        s.rig.tasks.append(asyncio.create_task(s.ctl.run(ready), name="test.lifecycle"))
        await advance_until(s.rig.clock, ready.is_set)
        await s.rig.clock.advance(1.0)
        assert s.ctl.state.value == "running"
        s.rig.fake.custom_mode = 0
        await advance_until(s.rig.clock, lambda: s.ctl.state.value != "running")
        assert s.ctl.pilot == "mode STABILIZE (rovapp set MANUAL)"


async def test_what_an_operator_reads_in_the_log() -> None:
    with capture_logs() as logs:
        async with running() as s:
            await s.rig.clock.advance(0.2)
            for _ in range(10):  # rovapp drives: a fresh command each 50 ms
                s.rig.bus.publish(Topics.FUSED, FusedCommand(s.rig.clock.now(), surge=0.2))
                await s.rig.clock.advance(0.05)
            await s.rig.clock.advance(0.0123456)  # an age with more than 4 decimals
            await s.submit("pause")  # accepted
            await s.submit("pause")  # refused: already paused
            await s.submit("pilot")
            now = s.ctl.takeovers[-1][0]
            last = s.output.last_drive_at
    commands = [e for e in logs if e["event"] == "operator command"]
    assert [(e["command"], e["accepted"], e["log_level"]) for e in commands] == [
        ("start", True, "info"),
        ("pause", True, "info"),
        ("pause", False, "warning"),
        ("pilot", True, "info"),
    ]
    refused = commands[2]
    assert (refused["who"], refused["state"], refused["component"]) == (
        "test",
        "paused",
        "lifecycle",
    )
    assert refused["reasons"] == [
        "not allowed in state paused (allowed: abort, pilot, resume, stop)"
    ]
    changes = [(e["previous"], e["state"], e["why"]) for e in logs if e["event"] == "lifecycle"]
    assert changes == [  # a state change is logged once, a refusal changes nothing
        ("idle", "running", "START by test"),
        ("running", "paused", "PAUSE by test"),
        ("paused", "pilot", "pilot took over: operator (test)"),
    ]
    (yielded,) = [e for e in logs if e["event"] == "pilot takeover: rovapp yields"]
    assert (yielded["sign"], yielded["state"], yielded["log_level"]) == (
        "operator (test)",
        "paused",
        "warning",
    )
    assert last is not None and yielded["last_drive_age_s"] == round(now - last, 4)


async def test_a_logger_given_is_the_one_used() -> None:
    with capture_logs() as logs:
        async with service(log=structlog.get_logger().bind(component="mine")) as s:
            await s.submit("stop")
    assert {e["component"] for e in logs if e["event"] == "operator command"} == {"mine"}


async def test_the_published_status_carries_the_takeover() -> None:
    async with running() as s:
        statuses = s.rig.bus.queue(Topics.LIFECYCLE, "test", maxsize=1000)
        await s.rig.clock.advance(0.5)
        _rc(s, ch5=1525)  # centred sticks: a GCS joystick at rest is a pilot too
        await s.rig.clock.advance(0.05)
        _rc(s, ch5=1525)
        await s.rig.clock.advance(0.0)
        now = s.rig.clock.now()
        last = None
        while (status := statuses.poll()) is not None:
            last = status
        assert last is not None and last.stamp == now and last.since == s.ctl.since == now
        assert (last.state, last.engaged, last.pilot) == (
            "pilot",
            False,
            "rc_channels ch5=1525 (centred: a GCS joystick at rest)",
        )
        assert (last.suspect_samples, last.neutral_interference) == (2, 2)
        answer = await s.ctl.submit("launch", "test")  # answered at once
        assert answer.stamp == s.rig.clock.now() and answer.command == "launch"
        assert answer.who == "test" and answer.accepted is False


async def test_a_boot_clock_sign_is_forgotten_once_an_armed_heartbeat_follows() -> None:
    async with running() as s:
        await s.rig.clock.advance(0.5)
        now = s.rig.clock.now()
        for boot_ms in (60_000.0, 1_000.0):  # a spurious step back of the boot clock ...
            attitude = MavlinkTelemetry(now, "ATTITUDE", {"time_boot_ms": boot_ms})
            s.rig.bus.publish(Topics.TELEMETRY, attitude)
        await s.rig.clock.advance(2.0)  # ... while HEARTBEATs still say armed, in its mode
        assert s.ctl.state.value == "running"
        s.rig.fake.armed = False  # so a later disarm is the pilot's
        await advance_until(s.rig.clock, lambda: s.ctl.state.value != "running", step=0.01)
        assert s.ctl.state.value == "idle" and s.ctl.pilot == "disarm"


async def test_a_completed_mission_finishes_the_run_neutral_then_disarmed() -> None:
    plan = MissionConfig(acquire=False, settle_s=0.5, circuits_per_depth=1, depths_m=(0.5,))
    async with service(plan=plan) as s:
        ready = asyncio.Event()
        s.rig.tasks.append(asyncio.create_task(s.ctl.run(ready), name="test.lifecycle"))
        await advance_until(s.rig.clock, ready.is_set)
        vehicle = MissionRig(plan, shared=(s.rig.clock, s.rig.bus, s.mission))
        vehicle.depth = 0.5
        await vehicle.run(0.1)  # the mission's sensors, fresh for START's checks
        s.sensors()
        assert (await s.submit("start")).accepted
        for _ in range(4):  # one circuit of four walls
            await vehicle.corner()
        assert s.mission.phase.value == "surface" and s.ctl.state.value == "running"
        vehicle.depth = 0.05
        await vehicle.run(1.0, lambda m: m.finished)
        await advance_until(s.rig.clock, lambda: s.ctl.state.value != "running")
        assert s.ctl.state.value == "finished" and s.ctl.reason == "mission complete"
        await advance_until(s.rig.clock, lambda: not s.rig.fake.armed)
        assert s.output.mode is OutputMode.OFF
