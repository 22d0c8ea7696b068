"""The command relay and START's checks without a simulator (room ``lifecycle``).

What an operator reads while the service starts (every command refused, saying what start-up
waits for) and when START is refused without a safety supervisor (each sensor topic older than
2 s named, with its age).
"""

from __future__ import annotations

from types import SimpleNamespace

from rovapp.bus import Bus
from rovapp.clock import VirtualClock
from rovapp.lifecycle.checks import start_problems
from rovapp.lifecycle.states import CommandRelay
from rovapp.messages import (
    CommandAnswer,
    DepthReading,
    HeadingReading,
    MavlinkTelemetry,
    RangeReading,
    SonarScan,
    Topics,
)
from rovapp.safety.watch import LEAK_BIT
from tests.faults.test_supervisor import Rig as SupervisorRig


class Target:
    """A command service that accepts everything and says so."""

    def __init__(self) -> None:
        self.asked: list[tuple[str, str]] = []

    async def submit(self, command: str, who: str) -> CommandAnswer:
        self.asked.append((command, who))
        return CommandAnswer(1.0, command, who, True, "running", ())

    def snapshot(self) -> dict[str, object]:
        return {"state": "idle", "reason": "service started", "allowed": ["start", "stop"]}


async def test_the_relay_refuses_until_it_has_a_target_and_start_up_is_done() -> None:
    clock = VirtualClock(3.0)
    relay = CommandRelay(clock)
    assert relay.snapshot() == {}
    answer = await relay.submit("start", "uid 1000")
    assert answer == CommandAnswer(
        3.0, "start", "uid 1000", False, "starting", ("the service is starting",)
    )
    target = Target()
    relay.target = target
    waiting = ["vehicle link", "sensors"]
    relay.starting = lambda: list(waiting)
    answer = await relay.submit("start", "uid 1000")
    assert answer.reasons == ("the service is starting: waiting for vehicle link; sensors",)
    assert not answer.accepted and answer.state == "starting" and target.asked == []
    assert relay.snapshot() == {
        "state": "starting",
        "reason": "vehicle link; sensors",
        "allowed": [],
    }
    waiting.clear()
    answer = await relay.submit("pause", "http 127.0.0.1")
    assert answer.accepted and target.asked == [("pause", "http 127.0.0.1")]
    assert relay.snapshot() == target.snapshot()


async def test_the_relay_without_a_target_refuses_even_when_start_up_is_done() -> None:
    relay = CommandRelay(VirtualClock())
    relay.starting = list  # nothing to wait for, but nothing to pass the command to
    answer = await relay.submit("stop", "config")
    assert not answer.accepted and answer.reasons == ("the service is starting",)


def _publish_all(bus: Bus, now: float) -> None:
    bus.publish(Topics.PING1D, RangeReading(now, 1.0, 1.0))
    bus.publish(Topics.SONAR, SonarScan(now, (180.0,), (1.0,), (1.0,), "t"))
    bus.publish(Topics.HEADING, HeadingReading(now, 90.0, "t"))
    bus.publish(Topics.DEPTH, DepthReading(now, 1.0, 0.0, 20.0, "t"))


async def test_without_a_supervisor_start_needs_the_link_and_every_sensor_fresh() -> None:
    clock = VirtualClock()
    bus = Bus(clock)
    down, up = SimpleNamespace(link_up=False), SimpleNamespace(link_up=True)
    assert start_problems(0.0, down, None, bus) == [
        "autopilot link down (no HEARTBEAT)",
        "sensor sensors.ping1d: stale (never heard)",
        "sensor sensors.sonar: stale (never heard)",
        "sensor sensors.heading: stale (never heard)",
        "sensor sensors.depth: stale (never heard)",
    ]
    _publish_all(bus, 0.0)
    await clock.advance(2.0)  # exactly 2 s old: still fresh
    assert start_problems(2.0, up, None, bus) == []
    bus.publish(Topics.HEADING, HeadingReading(2.0, 90.0, "t"))
    await clock.advance(0.25)
    assert start_problems(2.25, up, None, bus) == [
        "sensor sensors.ping1d: stale (last reading 2.2 s ago)",
        "sensor sensors.sonar: stale (last reading 2.2 s ago)",
        "sensor sensors.depth: stale (last reading 2.2 s ago)",
    ]


def test_with_a_supervisor_start_names_sensor_faults_active_faults_and_the_latch() -> None:
    rig = SupervisorRig()
    rig.run(0.0, 1.0)
    up = SimpleNamespace(link_up=True)
    assert start_problems(1.0, up, rig.sup, rig.bus) == []
    rig.run(1.05, 2.5, sonar=0.40)  # the wall closer than allowed: a fault, not a sensor's
    assert start_problems(2.5, up, rig.sup, rig.bus) == [
        "fault active: wall_too_close:wall (0.40 m (sonar 180°))"
    ]
    rig.run(2.55, 5.0)
    assert start_problems(5.0, up, rig.sup, rig.bus) == []  # cleared
    leak = {
        "onboard_control_sensors_enabled_extended": float(LEAK_BIT),
        "onboard_control_sensors_health_extended": 0.0,
    }
    rig.bus.publish(Topics.TELEMETRY, MavlinkTelemetry(5.0, "SYS_STATUS", leak))
    rig.run(5.05, 5.5)
    problems = start_problems(5.5, up, rig.sup, rig.bus)
    assert problems[0] == "failsafe latched (surface): STOP clears it"
    assert problems[1].startswith("fault active: leak:")
    rig.sup.check(13.0)  # every sensor silent for 7.5 s: judged by the watches, named once
    assert start_problems(13.0, up, rig.sup, rig.bus)[:4] == [
        f"sensor {name}: sensor_stale (no valid reading for 7.5 s)"
        for name in ("ping1d", "sonar", "heading", "depth")
    ]


def test_sensor_faults_are_named_once_by_their_watch_not_again_as_active_faults() -> None:
    rig = SupervisorRig()
    rig.run(0.0, 1.0)
    t = 1.05
    while t < 8.0:  # the Ping1D's last reading of each cycle is NaN
        rig.feed(t)
        rig.bus.publish(Topics.PING1D, RangeReading(t, float("nan"), 0.9))
        rig.sup.check(t)
        t += 0.05
    rig.sup.check(40.0)
    assert {kind for kind, _ in rig.sup.active} == {"sensor_invalid", "sensor_stale"}
    assert start_problems(40.0, SimpleNamespace(link_up=True), rig.sup, rig.bus) == [
        "sensor ping1d: sensor_invalid (NaN reading for 32.0 s)",
        "sensor sonar: sensor_stale (no valid reading for 32.0 s)",
        "sensor heading: sensor_stale (no valid reading for 32.0 s)",
        "sensor depth: sensor_stale (no valid reading for 32.0 s)",
    ]
