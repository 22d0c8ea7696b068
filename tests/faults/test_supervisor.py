"""The supervisor's rules on plain bus messages (no simulator): fast, one rule per test."""

from __future__ import annotations

import asyncio
import math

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

    def feed(self, t: float, *, sonar: float = 0.65, depth: float = 1.0) -> None:
        """Healthy readings of every sensor at ``t``."""
        self.link.beat(t, armed=True)
        self.bus.publish(Topics.PING1D, RangeReading(t, 0.65 + 0.001 * math.sin(t), 0.9))
        self.bus.publish(Topics.SONAR, SonarScan(t, ANGLES, (sonar,) * 5, (1.0,) * 5))
        self.bus.publish(Topics.HEADING, HeadingReading(t, 90.0 + math.sin(t), "compass"))
        self.bus.publish(
            Topics.DEPTH, DepthReading(t, depth + 0.001 * math.sin(t), 1.1e5, 15.0, "bar30")
        )

    def run(self, t0: float, t1: float, **kw: float) -> None:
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
    rig.run(1.05, 5.9, sonar=0.30)  # 4.85 s close: not yet
    assert not rig.sup.events
    rig.run(5.95, 6.5, sonar=0.30)
    assert [e.fault for e in rig.sup.events] == ["wall_too_close"]
    assert rig.gate.mode is GateMode.NEUTRAL and rig.mission.held
    rig.run(6.55, 7.0, sonar=0.35)  # hysteresis: 0.31 + 0.05 not yet clear
    assert rig.mission.held
    rig.run(7.05, 8.0, sonar=0.60)
    assert rig.gate.mode is GateMode.PASS and rig.mission.calls == ["hold", "resume"]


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


async def test_disarm_behind_our_back_is_an_autopilot_reset() -> None:
    rig = Rig()
    rig.run(0.0, 1.0)
    rig.link.beat(1.05, armed=False, custom_mode=19)
    rig.sup.check(1.05)
    await asyncio.sleep(0)  # the disarm task runs
    assert [e.fault for e in rig.sup.events] == ["autopilot_reset"]
    assert rig.output.stops == 1 and rig.mission.aborted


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
    rig.run(1.05, 17.0, sonar=0.30)  # held at the wall from 6 s; still there at 16 s
    kinds = [e.fault for e in rig.sup.events if e.active]
    assert kinds == ["wall_too_close", "hold_timeout"]
    assert rig.mission.aborted and rig.sup.reaction() is Reaction.ABORT
