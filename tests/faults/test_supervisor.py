"""The supervisor's rules on plain bus messages (no simulator): fast, one rule per test."""

from __future__ import annotations

import asyncio
import math
from typing import Any

import pytest

from rovapp.bus import Bus
from rovapp.clock import VirtualClock
from rovapp.messages import (
    DepthReading,
    FusedCommand,
    HeadingReading,
    MavlinkTelemetry,
    RangeReading,
    SensorHealth,
    SensorState,
    SonarScan,
    Topics,
)
from rovapp.safety.config import Reaction, SafetyConfig
from rovapp.safety.fakes import FakeLink, FakeMission, FakeOutput, RecordingWriter
from rovapp.safety.gate import GateMode, SafetyGate
from rovapp.safety.supervisor import SafetySupervisor
from rovapp.safety.watch import LEAK_BIT

ANGLES = (180.0, 172.0, 164.0, 156.0, 148.0)


class Rig:
    def __init__(self, config: SafetyConfig | None = None) -> None:
        self.clock = VirtualClock()
        self.bus = Bus(self.clock)
        self.link = FakeLink()
        self.link.beat(0.0, armed=True)
        self.output = FakeOutput()
        self.mission = FakeMission()
        self.writer = RecordingWriter()
        self.gate = SafetyGate(self.writer, 0.5)
        self.sup = SafetySupervisor(
            config or SafetyConfig(),
            self.bus,
            self.clock,
            gate=self.gate,
            output=self.output,
            link=self.link,
            mission=self.mission,
            flight_mode="ALT_HOLD",
        )
        self.sup.start(0.0)

    def feed(
        self,
        t: float,
        *,
        sonar: float | tuple[float, ...] = 0.82,
        ping: float = 0.65,
        ping_t: float | None = None,
        heading: float | None = None,
        depth: float = 1.0,
    ) -> None:
        """Healthy readings of every sensor at ``t`` (a scalar ``sonar``: every beam)."""
        ranges = sonar if isinstance(sonar, tuple) else (sonar,) * 5
        self.link.beat(t, armed=True)
        ping_t = t if ping_t is None else ping_t
        self.bus.publish(Topics.PING1D, RangeReading(ping_t, ping + 0.001 * math.sin(t), 0.9))
        self.bus.publish(Topics.SONAR, SonarScan(t, ANGLES, ranges, (1.0,) * 5))
        deg = 90.0 + math.sin(t) if heading is None else heading % 360.0
        self.bus.publish(Topics.HEADING, HeadingReading(t, deg, "compass"))
        self.bus.publish(
            Topics.DEPTH, DepthReading(t, depth + 0.001 * math.sin(t), 1.1e5, 15.0, "bar30")
        )

    def run(self, t0: float, t1: float, **kw: Any) -> None:
        t = t0
        while t <= t1 + 1e-9:
            self.feed(t, **kw)
            self.sup.check(t)
            t += 0.05


def test_healthy_readings_raise_nothing() -> None:
    rig = Rig()
    rig.run(0.0, 20.0)
    assert not rig.sup.events and rig.gate.mode is GateMode.PASS
    assert rig.mission.calls == []


def test_wall_too_close_holds_only_after_wall_hold_s_and_resumes() -> None:
    rig = Rig()
    rig.run(0.0, 1.0)
    rig.run(1.05, 1.95, sonar=0.40)  # 0.9 s closer than 0.45 m: not yet
    assert not rig.sup.events
    rig.run(2.0, 2.5, sonar=0.40)
    assert [(e.fault, e.source) for e in rig.sup.events] == [("wall_too_close", "wall")]
    assert rig.sup.events[0].detail == "0.40 m (sonar 180°)"
    assert rig.gate.mode is GateMode.NEUTRAL and rig.mission.held
    rig.run(2.55, 3.0, sonar=0.55)  # hysteresis: 0.45 + 0.15 not yet clear
    assert rig.mission.held
    rig.run(3.05, 4.0, sonar=0.65)
    assert rig.gate.mode is GateMode.PASS and rig.mission.calls == ["hold", "resume"]


def test_only_the_beams_on_the_followed_wall_count() -> None:
    """Forward beams at the next wall (a corner) are the mission's front net's, not ours."""
    rig = Rig()
    rig.run(0.0, 5.0, sonar=(0.82, 0.83, 0.30, 0.30, 0.30))
    assert not rig.sup.events
    rig.run(5.05, 7.0, sonar=(0.82, 0.40, 0.30, 0.30, 0.30))  # 172° is within 10° of 180°
    assert [e.fault for e in rig.sup.events] == ["wall_too_close"]
    assert rig.sup.events[0].detail == "0.40 m (sonar 172°)"


def test_the_ping1d_counts_while_fresh() -> None:
    rig = Rig()
    rig.run(0.0, 3.0, ping=0.40)
    assert [e.detail for e in rig.sup.events] == ["0.40 m (ping1d)"]
    rig = Rig()
    rig.run(0.0, 1.9, ping=0.40, ping_t=0.0)  # one reading at 0 s, never refreshed
    assert "wall_too_close" not in {e.fault for e in rig.sup.events}


def test_a_glint_then_a_normal_ping1d_is_no_episode() -> None:
    """One close sonar scan, then the Ping1D at its usual ~0.55 m (0.17 m short of the sonar).

    The Ping1D has no phantom: its band is the plain 0.05 m, so it does not carry the episode
    (found by an obstacle-variant mission).
    """
    rig = Rig()
    rig.run(0.0, 1.0, ping=0.55)
    rig.run(1.05, 1.2, sonar=0.42, ping=0.55)
    rig.run(1.25, 4.0, sonar=0.70, ping=0.55)
    assert not rig.sup.events
    rig.run(4.05, 4.2, sonar=0.42, ping=0.48)
    rig.run(4.25, 5.5, sonar=0.70, ping=0.48)  # ... but a Ping1D within ITS band does
    assert [e.detail for e in rig.sup.events] == ["0.48 m (ping1d)"]


def test_a_blind_zone_phantom_does_not_restart_the_hold() -> None:
    """Inside the sonar's blanking the wall reads ~0.45-0.6 m: within the hysteresis band."""
    rig = Rig()
    rig.run(0.0, 1.0)
    rig.run(1.05, 1.5, sonar=0.35)
    rig.run(1.55, 1.85, sonar=0.52)  # phantom: not closer than 0.45, not clear of 0.60
    rig.run(1.9, 2.1, sonar=0.40)
    # 1.0 s after the first close reading (one 50 ms cycle of float slack)
    assert [e.fault for e in rig.sup.events] == ["wall_too_close"]
    assert 2.05 - 1e-6 <= rig.sup.events[0].stamp <= 2.1 + 1e-6
    rig = Rig()
    rig.run(0.0, 1.0)
    rig.run(1.05, 1.5, sonar=0.35)
    rig.run(1.55, 2.2, sonar=0.48)  # the episode lasts through the band
    assert [e.detail for e in rig.sup.events] == ["0.48 m (sonar 180°)"]
    rig = Rig()
    rig.run(0.0, 3.0, sonar=0.48)  # the band alone starts nothing
    assert not rig.sup.events
    rig = Rig()
    rig.run(0.0, 1.0)
    rig.run(1.05, 1.5, sonar=0.35)
    rig.run(1.55, 1.6, sonar=0.62)  # clear: the hold starts again
    rig.run(1.65, 2.6, sonar=0.40)
    assert not rig.sup.events


def test_readings_while_turning_do_not_count() -> None:
    """A corner turn swings the next wall into the side beams; they count once steady."""
    rig = Rig()
    rig.run(0.0, 1.0)
    rig.mission.phase = "turn"
    t = 1.05
    while t <= 4.0 + 1e-9:  # a 45 °/s turn with the wall at 0.35 m
        rig.feed(t, sonar=0.35, heading=90.0 + 45.0 * (t - 1.0))
        rig.sup.check(t)
        t += 0.05
    assert not rig.sup.events
    rig.mission.phase = "follow"  # the settling-out still counts as the turn's (window)
    rig.run(4.05, 8.5, sonar=0.35, heading=225.0)  # steady: the 3 s window, then the 1 s hold
    assert [e.fault for e in rig.sup.events] == ["wall_too_close"]
    # The turn's last check at 4.0 s, wall_turn_window_s = 3 s, then 1 s of hold (one 50 ms
    # cycle of float slack).
    assert 8.05 - 1e-6 <= rig.sup.events[0].stamp <= 8.1 + 1e-6


def _corner(rig: Rig, recede: bool) -> None:
    """A corner turn as a wall-clock run flew it: 60° in 1 s, then a creep of 25° in 2.5 s.

    The next wall at 0.40 m through the turn; then the reacquisition at the same 0.40 m for
    1 s and, with ``recede``, away to 0.80 m over 2 s (else it stays at 0.40 m).
    """
    rig.run(0.0, 1.0, heading=180.0)
    rig.mission.phase = "turn"
    t = 1.05
    while t <= 4.5 + 1e-9:
        k = t - 1.0
        deg = 180.0 + (60.0 * k if k <= 1.0 else 60.0 + 10.0 * (k - 1.0))
        rig.feed(t, sonar=0.40, ping=0.40, heading=deg)
        rig.sup.check(t)
        t += 0.05
    rig.mission.phase = "reacquire"
    while t <= 12.0 + 1e-9:
        k = min(1.0, max(0.0, (t - 5.5) / 2.0)) if recede else 0.0
        d = 0.40 + 0.40 * k
        rig.feed(t, sonar=d, ping=d, heading=265.0)
        rig.sup.check(t)
        t += 0.05


def test_a_corner_turn_that_creeps_onto_its_heading_with_the_wall_close_is_no_fault() -> None:
    """Found by the wall-clock false-alarm sweep (ground truth recorded): the turn ended with
    under 30° of swing in its last 3 s and the new wall still at 0.40 m; judged by the swing,
    the readings counted 1 s before the reacquisition pulled away, and the mission paused."""
    rig = Rig()
    _corner(rig, recede=True)
    assert not rig.sup.events
    stuck = Rig()  # ... but a reacquisition that never pulls away is judged after the window
    _corner(stuck, recede=False)
    assert [e.fault for e in stuck.sup.events] == ["wall_too_close"]
    assert 4.5 + 3.0 + 1.0 - 1e-6 <= stuck.sup.events[0].stamp <= 8.6 + 1e-6


def test_a_corner_turn_that_ends_inside_wall_corner_m_is_a_fault() -> None:
    """A dead thruster's drift: the turn ends with the wall at the blanking's edge (0.30 m)."""
    rig = Rig()
    rig.run(0.0, 1.0, heading=180.0)
    rig.mission.phase = "turn"
    rig.run(1.05, 4.0, sonar=0.40, heading=270.0)  # on the heading: no swing to excuse it
    rig.mission.phase = "reacquire"
    rig.run(4.05, 4.5, sonar=0.40, heading=270.0)
    assert not rig.sup.events  # 0.40 m: the corner's wall, close by design
    rig.run(4.55, 6.0, sonar=0.30, heading=270.0)
    assert [e.detail for e in rig.sup.events] == ["0.30 m (sonar 180°)"]
    assert 5.55 - 1e-6 <= rig.sup.events[0].stamp <= 5.6 + 1e-6  # the 1 s hold


def _swing(rig: Rig, phase: str, closing: bool) -> None:
    """1 s steady, then 1.5 s swinging 40° at 0.35 m (closing from 0.6 m, or sitting there)."""
    rig.run(0.0, 1.0)
    rig.mission.phase = phase
    t = 1.05
    while t <= 2.5 + 1e-9:
        k = (t - 1.0) / 1.5
        rig.feed(t, sonar=0.6 - 0.25 * min(1.0, 2 * k) if closing else 0.35, heading=90 + 40 * k)
        rig.sup.check(t)
        t += 0.05
    rig.run(2.55, 4.0, sonar=0.35, heading=130.0)


def test_a_push_that_swings_more_than_the_turn_rule_still_trips() -> None:
    """Slewed 40° onto the followed wall while following it: the swing is no corner turn."""
    pushed = Rig()
    _swing(pushed, "follow", closing=True)
    assert [e.fault for e in pushed.sup.events] == ["wall_too_close"]
    # below 0.45 m from ~1.4 s, held 1 s: the swing hid nothing
    assert 2.3 <= pushed.sup.events[0].stamp <= 2.6
    # the same readings during the mission's corner turn (and 3 s after it) do not count
    turning = Rig()
    _swing(turning, "turn", closing=True)
    assert not turning.sup.events


def test_without_a_mission_a_swing_is_no_excuse() -> None:
    rig = Rig()
    rig.sup.mission = None
    _swing(rig, "turn", closing=False)
    assert [e.fault for e in rig.sup.events] == ["wall_too_close"]


def test_leak_surfaces_and_latches() -> None:
    rig = Rig()
    rig.run(0.0, 1.0)
    fields = {
        "onboard_control_sensors_enabled_extended": float(LEAK_BIT),
        "onboard_control_sensors_health_extended": 0.0,
    }
    rig.bus.publish(Topics.TELEMETRY, MavlinkTelemetry(1.0, "SYS_STATUS", fields))
    rig.run(1.05, 1.5)
    assert rig.sup.reaction() is Reaction.SURFACE and rig.gate.mode is GateMode.SURFACE
    assert rig.mission.aborted and rig.mission.calls[0].startswith("abort: failsafe leak")
    healthy = dict(fields, onboard_control_sensors_health_extended=float(LEAK_BIT))
    rig.bus.publish(Topics.TELEMETRY, MavlinkTelemetry(1.5, "SYS_STATUS", healthy))
    rig.run(1.55, 3.0)
    assert rig.gate.mode is GateMode.SURFACE  # latched: the run cannot safely go on


async def test_gate_replaces_commands_by_the_reaction() -> None:
    writer = RecordingWriter()
    gate = SafetyGate(writer, 0.4)
    cmd = FusedCommand(1.0, surge=0.3, heave=0.2, yaw=-0.1)
    await gate.write(cmd)
    gate.mode = GateMode.NEUTRAL
    await gate.write(cmd)
    gate.mode = GateMode.SURFACE
    await gate.write(cmd)
    assert writer.sent == [cmd, None, FusedCommand(1.0, heave=-0.4)]
    assert gate.overridden == 2


def test_depth_limit_surfaces() -> None:
    rig = Rig()
    rig.run(0.0, 1.0, depth=3.2)
    assert ("depth_limit", "depth") in rig.sup.active
    assert rig.gate.mode is GateMode.SURFACE


async def test_disarm_after_a_heartbeat_gap_is_an_autopilot_reset() -> None:
    rig = Rig()
    rig.run(0.0, 1.0)
    rig.link.beat(3.0, armed=False, custom_mode=19)  # 2 s of silence, back in MANUAL: a reboot
    rig.sup.check(3.0)
    await rig.sup.disarm_if_asked()  # what the safety.disarm task does
    resets = [e for e in rig.sup.events if e.fault == "autopilot_reset"]  # sensors stale too
    assert len(resets) == 1 and "heartbeat gap 2.0 s" in resets[0].detail
    assert rig.output.stops == 1 and rig.mission.aborted


async def test_disarm_after_the_boot_clock_went_back_is_an_autopilot_reset() -> None:
    rig = Rig()
    rig.run(0.0, 1.0)
    attitude = {"time_boot_ms": 80_000.0, "roll": 0.0, "pitch": 0.0, "yaw": 0.0}
    rig.bus.publish(Topics.TELEMETRY, MavlinkTelemetry(1.0, "ATTITUDE", attitude))
    rig.sup.check(1.0)
    rig.bus.publish(
        Topics.TELEMETRY, MavlinkTelemetry(1.04, "ATTITUDE", attitude | {"time_boot_ms": 40.0})
    )
    rig.link.beat(1.05, armed=False, custom_mode=19)  # no gap: the boot clock tells
    rig.sup.check(1.05)
    await rig.sup.disarm_if_asked()
    assert [(e.fault, e.detail.split(" (")[0]) for e in rig.sup.events] == [
        ("autopilot_reset", "disarmed after a reboot")
    ]


def test_a_disarm_without_a_reboot_sign_is_the_pilots_not_a_fault() -> None:
    # The lifecycle yields to the pilot (docs/operator.md); the supervisor judges nothing here.
    rig = Rig()
    rig.run(0.0, 1.0)
    rig.link.beat(1.05, armed=False, custom_mode=19)
    rig.sup.check(1.05)
    assert not rig.sup.events and rig.output.stops == 0


def test_faults_are_not_acted_on_while_rovapp_is_not_engaged() -> None:
    rig = Rig()
    rig.sup.engaged = lambda: False  # idle, or the pilot has the vehicle
    rig.run(0.0, 1.0, depth=3.2)
    assert ("depth_limit", "depth") in rig.sup.active  # reported
    assert rig.gate.mode is GateMode.PASS and rig.sup.latched is Reaction.NONE  # not acted on
    assert not rig.mission.aborted and rig.output.stops == 0


def test_our_own_disarm_is_not_a_fault() -> None:
    rig = Rig()
    rig.run(0.0, 1.0)
    rig.output.latched = True  # the output stage's safe_stop (shutdown)
    rig.link.beat(1.05, armed=False)
    rig.sup.check(1.05)
    assert not rig.sup.events


def test_rejected_no_echo_replies_are_life_but_bad_values_are_not() -> None:
    rig = Rig()
    t = 0.0
    for i in range(60):  # 3 s: Ping1D replying "confidence 0 %", others healthy
        t = i * 0.05
        rig.link.beat(t, armed=True)
        rig.bus.publish(Topics.HEADING, HeadingReading(t, 90.0 + math.sin(t), "compass"))
        rig.bus.publish(Topics.DEPTH, DepthReading(t, 1.0 + 0.001 * t, 1.1e5, 15.0, "bar30"))
        rig.bus.publish(Topics.SONAR, SonarScan(t, ANGLES, (0.65,) * 5, (1.0,) * 5))
        if i % 10 == 0:
            record = SensorHealth(
                t,
                "ping1d",
                SensorState.DEGRADED,
                0.0,
                None,
                rejected=i,
                detail="confidence 0 % below 0.01",
            )
            rig.bus.publish(Topics.HEALTH, record)
        rig.sup.check(t)
    assert not rig.sup.events
    stale = rig.sup.watches["heading"].fault(t + 1.5)
    assert stale is not None and stale[0] == "sensor_stale"


def test_a_hold_that_never_ends_aborts_after_hold_max_s() -> None:
    rig = Rig()
    rig.run(0.0, 1.0)
    rig.run(1.05, 17.0, sonar=0.30)  # held at the wall from 2 s; still there at 12 s
    kinds = [e.fault for e in rig.sup.events if e.active]
    assert kinds == ["wall_too_close", "hold_timeout"]
    assert rig.mission.aborted and rig.sup.reaction() is Reaction.ABORT


# What each reaction the config allows does while its fault is active: the gate's mode, what a
# command becomes on its way to the autopilot, the mission's hooks, the disarm, and the latch.
REACTION_EFFECTS = {
    # reaction: (gate mode, the command as sent, mission held, mission aborted, disarmed, latched)
    Reaction.NONE: (GateMode.PASS, "cmd", False, False, False, False),
    Reaction.PAUSE_HOLD: (GateMode.NEUTRAL, None, True, False, False, False),
    Reaction.NEUTRAL: (GateMode.NEUTRAL, None, False, False, False, False),
    Reaction.ABORT: (GateMode.PASS, "cmd", False, True, False, True),
    Reaction.SURFACE: (GateMode.SURFACE, "climb", False, True, False, True),
    Reaction.DISARM: (GateMode.NEUTRAL, None, False, True, True, True),
}


def test_every_reaction_kind_has_its_expected_effect() -> None:
    assert set(REACTION_EFFECTS) == set(Reaction)  # a new reaction kind needs a row here


def depth_limit_rig(reaction: Reaction) -> Rig:
    config = SafetyConfig.model_validate({"reactions": {"depth_limit": {"reaction": reaction}}})
    return Rig(config)


@pytest.mark.parametrize("reaction", list(Reaction))
async def test_each_reaction_reaches_the_gate_the_mission_and_the_output(
    reaction: Reaction,
) -> None:
    gate_mode, sent, held, aborted, disarmed, latched = REACTION_EFFECTS[reaction]
    rig = depth_limit_rig(reaction)
    rig.run(0.0, 1.0)
    assert rig.gate.mode is GateMode.PASS
    rig.run(1.05, 1.5, depth=3.2)  # below max_depth_m = 3.0
    await rig.sup.disarm_if_asked()  # what the safety.disarm task does
    assert ("depth_limit", "depth") in rig.sup.active
    assert rig.sup.reaction() is reaction
    assert rig.gate.mode is gate_mode
    cmd = FusedCommand(1.5, surge=0.4, heave=0.3, yaw=-0.2)
    await rig.gate.write(cmd)
    expected = {"cmd": cmd, None: None, "climb": FusedCommand(1.5, heave=-0.5)}[sent]
    assert rig.writer.sent[-1] == expected
    assert rig.mission.held is held
    assert rig.mission.aborted is aborted
    if aborted:
        assert rig.mission.calls[-1] == "abort: failsafe depth_limit:depth"
    assert rig.output.stops == (1 if disarmed else 0)
    assert rig.sup.latched is (reaction if latched else Reaction.NONE)
    status = rig.sup.status(1.5)
    assert status.output == ("disarmed" if disarmed else gate_mode.value)

    # The fault clears: the reversible reactions give the vehicle back, the latching ones stay.
    rig.run(1.55, 2.5)
    assert not rig.sup.active
    assert rig.gate.mode is (gate_mode if latched else GateMode.PASS)
    assert rig.mission.held is False
    assert rig.output.stops == (1 if disarmed else 0)  # one disarm, never repeated


@pytest.mark.parametrize("reaction", [Reaction.PAUSE_HOLD, Reaction.NEUTRAL])
def test_a_reversible_reaction_that_lasts_past_hold_max_s_aborts(reaction: Reaction) -> None:
    rig = depth_limit_rig(reaction)
    rig.run(0.0, 1.0)
    rig.run(1.05, 10.9, depth=3.2)  # 9.85 s: not yet
    assert not rig.mission.aborted and rig.gate.mode is GateMode.NEUTRAL
    rig.run(10.95, 12.0, depth=3.2)
    assert [e.fault for e in rig.sup.events if e.active] == ["depth_limit", "hold_timeout"]
    assert rig.mission.aborted and rig.sup.latched is Reaction.ABORT


async def test_the_disarm_runs_in_the_supervisors_task_group_and_its_failure_surfaces() -> None:
    """Structured: the disarm is ``safety.disarm`` inside ``run``; a failing one ends ``run``."""
    rig = depth_limit_rig(Reaction.DISARM)

    class BrokenOutput(FakeOutput):
        async def safe_stop(self) -> None:
            await super().safe_stop()
            raise RuntimeError("disarm refused")

    rig.sup.output = rig.output = BrokenOutput()
    for t in (0.0, 0.05):
        rig.feed(t, depth=3.2)
    task = asyncio.ensure_future(rig.sup.run(asyncio.Event()))
    while not task.done():
        rig.feed(rig.clock.now(), depth=3.2)
        await rig.clock.advance(0.05)
    with pytest.raises(ExceptionGroup) as caught:
        await task
    assert [type(e) for e in caught.value.exceptions] == [RuntimeError]
    assert rig.output.stops == 1  # the disarm ran, once
