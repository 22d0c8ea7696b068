"""Supervisor edges the rule tests leave out, found by mutation testing (room ``safety``).

A sensor lost after ``sensor_lost_s`` (each sensor on its own clock), the ``failsafe`` log
event operators read in the journal, a disarm that is still running, an operator STOP
(``clear_latch``) and a new run (``new_run``); the detectors (leak, reboot, sensor health,
the dead-thruster roll test) at the edges of their rules.
"""

from __future__ import annotations

import asyncio
import math

import pytest
from structlog.testing import capture_logs

from rovapp.messages import (
    DepthReading,
    HeadingReading,
    MavlinkTelemetry,
    RangeReading,
    SafetyStatus,
    SensorHealth,
    SensorState,
    SonarScan,
    ThrusterCheck,
    Topics,
)
from rovapp.safety.config import Reaction, SafetyConfig, SensorWatchConfig, ThrusterWatchConfig
from rovapp.safety.fakes import FakeOutput
from rovapp.safety.gate import GateMode
from rovapp.safety.thrusters import ThrusterWatch, efforts, servo_pwm
from rovapp.safety.wall import WallWatch
from rovapp.safety.watch import LEAK_BIT, RebootWatch, SensorWatch, leak_reported

from .test_supervisor import ANGLES, Rig
from .test_thrusters import attitude, servo


def feed_all_but(rig: Rig, t: float, silent: set[str]) -> None:
    """Healthy readings at ``t`` of every sensor not in ``silent``."""
    rig.link.beat(t, armed=True)
    if "ping1d" not in silent:
        rig.bus.publish(Topics.PING1D, RangeReading(t, 0.65 + 0.001 * math.sin(t), 0.9))
    if "sonar" not in silent:
        rig.bus.publish(Topics.SONAR, SonarScan(t, ANGLES, (0.82,) * 5, (1.0,) * 5))
    if "heading" not in silent:
        rig.bus.publish(Topics.HEADING, HeadingReading(t, 90.0 + math.sin(t), "compass"))
    if "depth" not in silent:
        rig.bus.publish(
            Topics.DEPTH, DepthReading(t, 1.0 + 0.001 * math.sin(t), 1.1e5, 15.0, "bar30")
        )


def active_at(rig: Rig, t0: float, t1: float, silent_from: dict[str, float]) -> None:
    t = t0
    while t <= t1 + 1e-9:
        feed_all_but(rig, t, {s for s, since in silent_from.items() if t >= since})
        rig.sup.check(t)
        t = round(t + 0.05, 6)


def test_each_sensor_is_lost_sensor_lost_s_after_its_own_fault() -> None:
    """Depth silent from 1 s, heading from 2 s (stale after 1 s each): lost 2 s later, each."""
    rig = Rig(SafetyConfig(sensor_lost_s=2.0))
    silent = {"depth": 1.0, "heading": 2.0}
    active_at(rig, 0.0, 3.0, silent)
    since = {s: f.since for (k, s), f in rig.sup.active.items() if k == "sensor_stale"}
    assert set(since) == {"depth", "heading"}
    assert since["depth"] < since["heading"]
    active_at(rig, 3.05, since["depth"] + 2.0, silent)
    assert ("sensor_lost", "depth") not in rig.sup.active  # not yet: > sensor_lost_s
    active_at(rig, since["depth"] + 2.05, since["heading"] + 2.0, silent)
    assert ("sensor_lost", "depth") in rig.sup.active
    assert ("sensor_lost", "heading") not in rig.sup.active  # its own clock, not depth's
    active_at(rig, since["heading"] + 2.05, since["heading"] + 2.1, silent)
    assert ("sensor_lost", "heading") in rig.sup.active
    lost = [e for e in rig.sup.events if e.fault == "sensor_lost" and e.active]
    assert [(e.source, e.reaction) for e in lost] == [("depth", "surface"), ("heading", "surface")]
    assert rig.sup.reaction() is Reaction.SURFACE and rig.gate.mode is GateMode.SURFACE


def test_failsafe_transitions_are_structured_log_events() -> None:
    with capture_logs() as logs:
        rig = Rig()
        rig.run(0.0, 1.0)
        rig.run(1.05, 1.2, depth=3.2)
        rig.run(1.25, 1.4)
    failsafe = [e for e in logs if e["event"] == "failsafe"]
    assert failsafe == [
        {
            "event": "failsafe",
            "component": "safety",
            "fault": "depth_limit",
            "source": "depth",
            "reaction": "surface",
            "active": True,
            "detail": pytest.approx(failsafe[0]["detail"]),
            "count": 1,
            "max_reaction_s": 0.5,
            "log_level": "warning",
        },
        {
            "event": "failsafe",
            "component": "safety",
            "fault": "depth_limit",
            "source": "depth",
            "reaction": "surface",
            "active": False,
            "detail": failsafe[1]["detail"],
            "count": 1,
            "max_reaction_s": 0.5,
            "log_level": "info",
        },
    ]
    assert failsafe[0]["detail"].endswith(" m") and failsafe[0]["detail"].startswith("3.2")


class SlowStop(FakeOutput):
    """An output stage whose stop sequence takes until the test releases it."""

    def __init__(self) -> None:
        super().__init__()
        self.release = asyncio.Event()
        self.started = 0

    async def safe_stop(self) -> None:
        self.started += 1
        await self.release.wait()
        await super().safe_stop()


def disarm_rig() -> Rig:
    return Rig(SafetyConfig.model_validate({"reactions": {"depth_limit": {"reaction": "disarm"}}}))


async def test_a_running_disarm_is_not_asked_again_and_status_says_disarmed() -> None:
    rig = disarm_rig()
    rig.sup.output = rig.output = out = SlowStop()
    rig.run(0.0, 0.5)
    rig.run(0.55, 0.6, depth=3.2)
    task = asyncio.ensure_future(rig.sup.disarm_if_asked())
    await asyncio.sleep(0)
    assert out.started == 1
    rig.run(0.65, 1.0, depth=3.2)  # still running: no second request
    await rig.sup.disarm_if_asked()
    assert out.started == 1
    assert rig.sup.status(1.0).output == "disarmed"
    assert rig.gate.mode is GateMode.NEUTRAL
    out.release.set()
    await task
    assert out.stops == 1 and rig.sup.status(1.0).output == "disarmed"


async def test_an_operator_stop_clears_the_latch_and_a_later_fault_disarms_again() -> None:
    rig = disarm_rig()
    rig.run(0.0, 0.5)
    rig.run(0.55, 0.6, depth=3.2)
    await rig.sup.disarm_if_asked()
    assert rig.output.stops == 1
    rig.run(0.65, 1.0)  # the fault clears; the disarm latched
    assert rig.sup.latched is Reaction.DISARM and rig.gate.mode is GateMode.NEUTRAL
    rig.sup.clear_latch()
    assert rig.sup.latched is Reaction.NONE and rig.sup.reaction() is Reaction.NONE
    rig.output.latched = False  # the lifecycle re-arms for the next START
    rig.run(1.05, 1.5)
    assert rig.gate.mode is GateMode.PASS
    assert rig.sup.status(1.5).output == "pass"
    rig.run(1.55, 1.6, depth=3.2)
    await rig.sup.disarm_if_asked()
    assert rig.output.stops == 2


def test_clear_latch_keeps_a_running_disarm() -> None:
    """STOP while the disarm still runs: it is not forgotten (it finishes, once)."""
    rig = disarm_rig()
    rig.run(0.0, 0.5)
    rig.run(0.55, 0.6, depth=3.2)  # asked, not yet carried out
    rig.sup.clear_latch()
    assert rig.sup.status(0.6).output == "disarmed"


def _roll(rig: Rig, t0: float, t1: float) -> None:
    """Rolled against the roll loop (a dead vertical thruster), as in test_thrusters."""
    i = 0
    t = t0
    while t <= t1 + 1e-9:
        rig.feed(t)
        if i % 2 == 0:
            rig.bus.publish(Topics.TELEMETRY, MavlinkTelemetry(t, "ATTITUDE", attitude(-6.0)))
        if i % 4 == 0:
            fields = servo(roll=0.15, down=0.3)
            rig.bus.publish(Topics.TELEMETRY, MavlinkTelemetry(t, "SERVO_OUTPUT_RAW", fields))
        rig.sup.check(t)
        i += 1
        t = round(t0 + i * 0.05, 6)


def _thruster_faults(rig: Rig) -> list[float]:
    return [e.stamp for e in rig.sup.events if e.fault == "thruster_fault" and e.active]


def test_a_new_run_restarts_the_dead_thruster_count() -> None:
    hold = ThrusterWatchConfig().roll_hold_s
    rig = Rig()
    rig.run(0.0, 1.0)
    _roll(rig, 1.05, 1.05 + 0.7 * hold)
    rig.sup.new_run()  # START: the samples of the last run are forgotten
    _roll(rig, 1.1 + 0.7 * hold, 1.05 + hold + 0.5)
    assert _thruster_faults(rig) == []  # would have tripped by 1.05 + hold + 0.5 without it
    _roll(rig, 1.1 + hold + 0.5, 2.0 + 2 * hold)
    assert len(_thruster_faults(rig)) == 1  # the fresh count still trips


def test_a_new_run_keeps_a_switched_off_detector_off() -> None:
    rig = Rig(SafetyConfig(thrusters=ThrusterWatchConfig(enabled=False)))
    rig.sup.new_run()
    assert rig.sup.thrusters is None


def test_the_package_exports_resolve_lazily_to_their_modules() -> None:
    from rovapp import safety
    from rovapp.safety import config, gate, supervisor

    for name in safety.__all__:
        module = {"GateMode": gate, "SafetyGate": gate, "SafetySupervisor": supervisor}.get(
            name, config
        )
        assert getattr(safety, name) is getattr(module, name)
    with pytest.raises(AttributeError, match=r"module 'rovapp\.safety' has no attribute 'Nope'"):
        _ = safety.Nope


# -- the detectors ------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("fields", "leak"),
    [
        ({}, False),  # an autopilot without the extended fields
        ({"onboard_control_sensors_enabled_extended": LEAK_BIT}, True),  # health missing: not ok
        (
            {
                "onboard_control_sensors_enabled_extended": LEAK_BIT,
                "onboard_control_sensors_health_extended": LEAK_BIT,
            },
            False,
        ),
        (
            {
                "onboard_control_sensors_enabled_extended": LEAK_BIT | 1,
                "onboard_control_sensors_health_extended": 1,
            },
            True,
        ),
        (
            {
                "onboard_control_sensors_enabled_extended": 1,
                "onboard_control_sensors_health_extended": 0,
            },
            False,  # another sensor unhealthy: no leak sensor, no leak
        ),
        ({"onboard_control_sensors_health_extended": 0}, False),
    ],
)
def test_a_leak_is_the_enabled_leak_sensor_reporting_unhealthy(
    fields: dict[str, float], leak: bool
) -> None:
    assert leak_reported(fields) is leak


def test_a_rejected_reply_after_bad_values_is_life_and_later_silence_is_stale() -> None:
    watch = SensorWatch("ping1d", SensorWatchConfig(min_value=0.0), 0.0)
    watch.offer(-1.0, 0.5)  # out of range
    assert watch.fault(1.6) == ("sensor_invalid", f"{watch.last_invalid} for 1.6 s")
    watch.alive(1.6)  # the device answered (no echo): alive, nothing invalid pending
    assert watch.fault(2.0) is None
    assert watch.fault(2.7) == ("sensor_stale", "no valid reading for 1.1 s")


def test_a_boot_clock_more_than_a_second_back_is_a_reboot() -> None:
    jitter = RebootWatch(1.6)
    jitter.boot_time(5000.0, 1.0)
    jitter.boot_time(4000.0, 1.1)  # exactly 1 s back: reordered or jittered, not a reboot
    assert not jitter.rebooted
    jitter.boot_time(9000.0, 1.2)  # forward: fine
    assert not jitter.rebooted
    back = RebootWatch(1.6)
    back.boot_time(5000.0, 10.0)
    back.boot_time(3999.0, 10.1)
    assert back.rebooted and back.sign == "boot time went back"
    back.clear(10.0)  # a HEARTBEAT from before the sign explains nothing
    assert back.rebooted
    back.clear(10.1)
    assert not back.rebooted


async def test_the_supervisor_checks_on_its_rate_grid_with_a_named_disarm_task() -> None:
    rig = Rig()
    task = asyncio.create_task(rig.sup.run(asyncio.Event()), name="test.safety")
    await rig.clock.settle()
    assert "safety.disarm" in {t.get_name() for t in asyncio.all_tasks()}
    await rig.clock.advance(1.2)  # no sensor fed: every sensor stale after 1 s
    first = min(e.stamp for e in rig.sup.events)
    assert first == pytest.approx(1.05)  # the first check past 1 s at 20 Hz
    task.cancel()
    await asyncio.gather(task, return_exceptions=True)


def test_a_compass_health_record_counts_for_the_heading_watch() -> None:
    config = SafetyConfig.model_validate({"sensors": {"heading": {"alive_reject": "no fix"}}})
    rig = Rig(config)
    t = 0.0
    for i in range(40):  # 2 s: the compass only rejects ("no fix"), the rest is healthy
        t = i * 0.05
        feed_all_but(rig, t, {"heading"})
        record = SensorHealth(
            t, "compass", SensorState.DEGRADED, 0.0, None, rejected=i, detail="no fix"
        )
        rig.bus.publish(Topics.HEALTH, record)
        rig.sup.check(t)
    assert not rig.sup.events  # alive, though it published nothing for 2 s


def test_a_sensor_that_changes_fault_kind_stays_lost() -> None:
    """Depth silent from 1 s (stale at 2 s, lost after 4 s), then NaN readings from 5 s.

    Faulty all along: sensor_lost neither clears nor fires twice (it did, at 5.05 s and 7.05 s,
    while the new kind's start was taken as the fault's), and the hold counts from 2 s.
    """
    rig = Rig(SafetyConfig(sensor_lost_s=2.0, hold_max_s=4.5))
    t = 0.0
    while t <= 9.0:
        feed_all_but(rig, t, {"depth"} if t >= 1.0 else set())
        if t >= 5.0:
            rig.bus.publish(Topics.DEPTH, DepthReading(t, math.nan, 1.1e5, 15.0, "bar30"))
        rig.sup.check(t)
        t = round(t + 0.05, 6)
    events = [(e.stamp, e.fault, e.active) for e in rig.sup.events if e.source == "depth"]
    assert events == [
        (2.0, "sensor_stale", True),
        (4.05, "sensor_lost", True),
        (5.0, "sensor_invalid", True),
        (5.0, "sensor_stale", False),
        (6.55, "hold_timeout", True),  # hold_max_s after 2.0 (not after 5.0)
    ]
    assert rig.sup.active[("sensor_invalid", "depth")].since == 2.0


# -- the dead-thruster detector: its PWM window and each condition of the roll test ----------
#: The roll loop pushing back against a roll to port (-): a positive roll effort.
FIGHTING = servo(roll=0.15, down=0.29)


@pytest.mark.parametrize(
    ("pwm", "usable"),
    [(800.0, True), (2200.0, True), (799.5, False), (2200.5, False), (0.0, False)],
)
def test_a_servo_output_is_usable_within_800_to_2200_us(pwm: float, usable: bool) -> None:
    fields = {f"servo{i}_raw": 1500.0 for i in range(1, 7)} | {"servo3_raw": pwm}
    assert (servo_pwm(fields) is not None) is usable
    missing = {f"servo{i}_raw": 1500.0 for i in range(1, 6)}  # no servo6
    assert servo_pwm(missing) is None


def _judged(
    config: ThrusterWatchConfig, samples: list[tuple[float, float, float]]
) -> ThrusterWatch:
    """(servo stamp, attitude stamp, roll deg) per sample: a fighting effort, then the roll."""
    watch = ThrusterWatch(config)
    for servo_t, attitude_t, roll_deg in samples:
        watch.offer_servo(FIGHTING, servo_t)
        watch.offer_attitude(attitude(roll_deg), attitude_t)
    return watch


QUICK = ThrusterWatchConfig(roll_hold_s=0.1)


def test_a_roll_exactly_at_the_limit_counts() -> None:
    at = -QUICK.roll_limit_deg
    assert _judged(QUICK, [(10.0, 10.0, at), (10.2, 10.2, at)]).fault() is not None
    inside = at * 0.99
    assert _judged(QUICK, [(10.0, 10.0, inside), (10.2, 10.2, inside)]).fault() is None


def test_an_effort_exactly_effort_max_age_old_is_still_fresh() -> None:
    age = QUICK.effort_max_age_s  # 0.5 s
    fresh = ThrusterWatch(QUICK)
    fresh.offer_servo(FIGHTING, 10.0)
    fresh.offer_attitude(attitude(-6.0), 10.0)
    fresh.offer_attitude(attitude(-6.0), 10.0 + age)
    assert fresh.fault() is not None
    stale = ThrusterWatch(QUICK)
    stale.offer_servo(FIGHTING, 10.0)
    stale.offer_attitude(attitude(-6.0), 10.0)
    stale.offer_attitude(attitude(-6.0), 10.0 + age + 0.01)
    assert stale.fault() is None


def test_one_attitude_gap_counts_at_most_one_second() -> None:
    """Samples at 0, 1.9 and 2.0 s: 1.0 + 0.1 s of roll, not 2.0 s (roll_hold_s)."""
    watch = _judged(ThrusterWatchConfig(), [(0.0, 0.0, -6.0), (1.9, 1.9, -6.0), (2.0, 2.0, -6.0)])
    assert watch.fault() is None
    assert watch.highest_roll_s == pytest.approx(1.1)


def test_a_roll_effort_with_the_rolls_sign_is_not_fighting() -> None:
    helping = servo(roll=-0.15, down=0.29)  # pushes further into the roll: not a dead thruster
    watch = ThrusterWatch(QUICK)
    for t in (0.0, 0.1, 0.2, 0.3):
        watch.offer_servo(helping, t)
        watch.offer_attitude(attitude(-6.0), t)
    assert watch.fault() is None


def test_attitude_before_any_servo_output_is_not_judged() -> None:
    watch = ThrusterWatch(QUICK)
    for t in (0.0, 0.1, 0.2):
        watch.offer_attitude(attitude(-6.0), t)
    assert watch.fault() is None and watch.highest_roll_s == 0.0


def test_a_detection_stays_as_found() -> None:
    watch = _judged(QUICK, [(0.0, 0.0, -6.0), (0.2, 0.2, -6.0)])
    found = watch.fault()
    assert found is not None and found[0] == "thruster5"
    for t in (0.3, 0.4, 0.5):
        watch.offer_servo(FIGHTING, t)
        watch.offer_attitude(attitude(-6.0 - 10 * t), t)
    assert watch.fault() == found
    assert math.isclose(watch.highest_roll_s, 0.2)


# -- the wall check's turn excuse: the heading swing in the window --------------------------------
def _excused(headings: list[tuple[float, float]], turn_deg: float, now: float = 10.0) -> bool:
    """Whether a wall at 0.40 m is excused as the mission's own turn (hold 0: else a fault)."""
    watch = WallWatch(SafetyConfig(wall_hold_s=0.0, wall_turn_deg=turn_deg))
    watch.mission_turning(now)
    for t, deg in headings:
        watch.heading(t, deg)
    return watch.check(now, SonarScan(now, ANGLES, (0.40,) * 5, (1.0,) * 5), None) is None


@pytest.mark.parametrize(
    ("headings", "swing"),
    [
        ([(9.0, 90.0), (10.0, 100.0)], 10.0),
        ([(9.0, 350.0), (10.0, 10.0)], 20.0),  # across north
        ([(8.0, 90.0), (9.0, 95.0), (10.0, 130.0)], 40.0),  # measured from the newest
        ([(7.0, 0.0), (10.0, 30.0)], 30.0),  # exactly wall_turn_window_s old: still in it
        ([(6.5, 0.0), (10.0, 30.0)], 0.0),  # older: out of the window
        ([], 0.0),
    ],
)
def test_a_swing_excuses_a_close_wall_only_beyond_wall_turn_deg(
    headings: list[tuple[float, float]], swing: float
) -> None:
    if swing > 0.0:
        assert _excused(headings, swing - 0.5)
    assert not _excused(headings, max(swing, 0.5))  # a swing of exactly wall_turn_deg is none


@pytest.mark.parametrize(("roll_deg", "dead"), [(-6.0, "thruster5"), (6.0, "thruster6")])
@pytest.mark.parametrize("down", [0.29, 0.05])
def test_the_dead_vertical_is_named_by_the_sign_of_the_roll(
    roll_deg: float, dead: str, down: float
) -> None:
    """Also with little down effort, where thruster 6 runs in reverse (m6 < 0)."""
    pushing_back = servo(roll=-0.15 * math.copysign(1.0, roll_deg), down=down)
    watch = ThrusterWatch(QUICK)
    for t in (0.0, 0.2):
        watch.offer_servo(pushing_back, t)
        watch.offer_attitude(attitude(roll_deg), t)
    found = watch.fault()
    assert found is not None and found[0] == dead


def _raw(servo5: float, servo6: float) -> dict[str, float]:
    return {f"servo{i}_raw": 1500.0 for i in range(1, 5)} | {
        "servo5_raw": servo5,
        "servo6_raw": servo6,
    }


def test_a_roll_effort_of_exactly_roll_effort_min_is_fighting() -> None:
    at_min = _raw(1516.0, 1484.0)  # roll effort (0.04 + 0.04) / 2 = 0.04
    watch = ThrusterWatch(QUICK)
    for t in (0.0, 0.2):
        watch.offer_servo(at_min, t)
        watch.offer_attitude(attitude(-6.0), t)
    assert watch.fault() is not None
    below = _raw(1515.0, 1485.0)
    watch = ThrusterWatch(QUICK)
    for t in (0.0, 0.2):
        watch.offer_servo(below, t)
        watch.offer_attitude(attitude(-6.0), t)
    assert watch.fault() is None


def test_a_roll_held_exactly_roll_hold_s_is_a_dead_thruster() -> None:
    config = ThrusterWatchConfig(roll_hold_s=0.5)
    assert _judged(config, [(10.0, 10.0, -6.0), (10.5, 10.5, -6.0)]).fault() is not None
    assert _judged(config, [(10.0, 10.0, -6.0), (10.25, 10.25, -6.0)]).fault() is None


def test_an_attitude_without_roll_or_rate_is_skipped() -> None:
    watch = ThrusterWatch(QUICK)
    for t in (0.0, 0.2, 0.4):
        watch.offer_servo(FIGHTING, t)
        watch.offer_attitude({"roll": math.radians(-6.0)}, t)  # no yawspeed
        watch.offer_attitude({"yawspeed": 0.0}, t)  # no roll
    assert watch.fault() is None and watch.highest_roll_s == 0.0


# -- the autopilot link -------------------------------------------------------------------------
async def test_a_lost_link_disarms_but_a_link_never_up_is_no_fault() -> None:
    never = Rig()
    never.link.link_up = False
    never.run(0.0, 0.5)
    assert ("link_lost", "autopilot") not in never.sup.active
    rig = Rig()
    rig.run(0.0, 0.5)
    rig.link.link_up = False
    rig.sup.check(0.55)
    await rig.sup.disarm_if_asked()
    lost = [e for e in rig.sup.events if e.fault == "link_lost"]
    assert [(e.source, e.reaction, e.detail) for e in lost] == [
        ("autopilot", "disarm", "autopilot HEARTBEAT lost")
    ]
    assert rig.output.stops == 1 and rig.gate.mode is GateMode.NEUTRAL


async def test_a_mode_change_after_a_reboot_is_an_autopilot_reset() -> None:
    rig = Rig()
    rig.run(0.0, 1.0)
    rig.link.beat(3.0, armed=True, custom_mode=19)  # a 2 s gap, armed, but in MANUAL
    rig.sup.check(3.0)
    resets = [e for e in rig.sup.events if e.fault == "autopilot_reset"]
    assert [e.detail for e in resets] == [
        "mode MANUAL after a reboot (heartbeat gap 2.0 s), expected ALT_HOLD"
    ]


def test_an_armed_vehicle_in_our_mode_after_a_gap_is_no_reset() -> None:
    rig = Rig()
    rig.run(0.0, 1.0)
    rig.link.beat(3.0, armed=True)  # a gap, but the vehicle is as rovapp left it
    rig.sup.check(3.0)
    assert not [e for e in rig.sup.events if e.fault == "autopilot_reset"]


@pytest.mark.parametrize("how", ["never armed", "mission finished", "output stopped"])
def test_a_reboot_sign_is_no_reset_when_rovapp_was_not_driving(how: str) -> None:
    rig = Rig()
    if how == "never armed":
        rig.link.beat(0.0, armed=False)
        for t in (0.0, 0.5, 1.0):
            feed_all_but(rig, t, set())
            rig.link.beat(t, armed=False)
            rig.sup.check(t)
    else:
        rig.run(0.0, 1.0)
        if how == "mission finished":
            rig.mission.finished = True
        else:
            rig.output.latched = True
    rig.link.beat(3.0, armed=False, custom_mode=19)  # a gap: what a reboot looks like
    rig.sup.check(3.0)
    assert not [e for e in rig.sup.events if e.fault == "autopilot_reset"]


def test_a_boot_clock_reset_then_a_heartbeat_as_we_left_it_clears_the_sign() -> None:
    rig = Rig()
    rig.run(0.0, 1.0)
    attitude_fields = {"time_boot_ms": 80_000.0, "roll": 0.0, "pitch": 0.0, "yaw": 0.0}
    rig.bus.publish(Topics.TELEMETRY, MavlinkTelemetry(1.0, "ATTITUDE", attitude_fields))
    rig.sup.check(1.0)
    back = attitude_fields | {"time_boot_ms": 40.0}
    rig.bus.publish(Topics.TELEMETRY, MavlinkTelemetry(1.04, "ATTITUDE", back))
    rig.link.beat(1.05, armed=True)  # armed in ALT_HOLD, after the sign: explained
    rig.sup.check(1.05)
    rig.link.beat(1.1, armed=False, custom_mode=19)  # now a disarm is the pilot's
    rig.sup.check(1.1)
    assert not [e for e in rig.sup.events if e.fault == "autopilot_reset"]


def test_the_most_severe_reaction_wins_not_the_first_by_name() -> None:
    config = SafetyConfig.model_validate({"reactions": {"depth_limit": {"reaction": "disarm"}}})
    rig = Rig(config)
    rig.run(0.0, 0.5)
    leak = {"onboard_control_sensors_enabled_extended": LEAK_BIT}
    rig.bus.publish(Topics.TELEMETRY, MavlinkTelemetry(0.55, "SYS_STATUS", leak))
    rig.run(0.55, 0.6, depth=3.2)  # a leak (surface) and the depth limit (disarm) at once
    assert rig.sup.reaction() is Reaction.DISARM
    assert rig.gate.mode is GateMode.NEUTRAL and rig.sup.status(0.6).output == "disarmed"


def test_telemetry_of_one_cycle_is_all_read_in_that_cycle() -> None:
    rig = Rig(SafetyConfig(thrusters=ThrusterWatchConfig(enabled=False)))
    rig.run(0.0, 0.5)
    rig.bus.publish(Topics.TELEMETRY, MavlinkTelemetry(0.52, "SERVO_OUTPUT_RAW", FIGHTING))
    rig.bus.publish(Topics.TELEMETRY, MavlinkTelemetry(0.53, "ATTITUDE", attitude(-6.0)))
    leak = {"onboard_control_sensors_enabled_extended": LEAK_BIT}
    rig.bus.publish(Topics.TELEMETRY, MavlinkTelemetry(0.54, "SYS_STATUS", leak))
    rig.run(0.55, 0.55)
    assert [e.fault for e in rig.sup.events] == ["leak"]
    assert rig.sup.events[0].stamp == 0.55


def test_a_hold_exactly_hold_max_s_long_is_not_yet_a_timeout() -> None:
    config = SafetyConfig.model_validate(
        {"hold_max_s": 0.5, "reactions": {"depth_limit": {"reaction": "pause_hold"}}}
    )
    rig = Rig(config)
    for t in (0.0, 0.25, 0.5, 0.75):
        rig.feed(t)
        rig.sup.check(t)
    for t in (1.0, 1.25, 1.5):  # the fault from 1.0: exactly 0.5 s at 1.5
        rig.feed(t, depth=3.2)
        rig.sup.check(t)
    assert ("hold_timeout", "depth") not in rig.sup.active
    rig.feed(1.75, depth=3.2)
    rig.sup.check(1.75)
    timeout = rig.sup.active[("hold_timeout", "depth")]
    assert timeout.detail == "depth_limit for 0.8 s"


# -- one sensor's health at the edges of its thresholds -------------------------------------------
def test_a_sensor_is_stale_only_past_stale_s_and_stuck_only_past_stuck_s() -> None:
    config = SensorWatchConfig(stale_s=1.0, stuck_s=2.0)
    watch = SensorWatch("depth", config, 0.0)
    watch.offer(1.0, 0.0)
    assert watch.fault(1.0) is None  # exactly stale_s of silence: not yet
    assert watch.fault(1.25) == ("sensor_stale", "no valid reading for 1.2 s")
    stuck = SensorWatch("depth", config, 0.0)
    for t in (0.0, 0.5, 1.0, 1.5, 2.0):
        stuck.offer(1.0, t)  # the same value, still arriving
    assert stuck.fault(2.0) is None  # exactly stuck_s unchanged: not yet
    stuck.offer(1.0, 2.25)
    assert stuck.fault(2.25) == ("sensor_stuck", "identical readings for 2.2 s")
    stuck.offer(1.5, 2.5)  # it moves again
    assert stuck.fault(2.5) is None


def test_stuck_needs_readings_that_keep_coming() -> None:
    watch = SensorWatch("depth", SensorWatchConfig(stale_s=1.0, stuck_s=0.5), 0.0)
    watch.offer(1.0, 0.0)
    watch.offer(1.0, 0.75)
    assert watch.fault(0.75) == ("sensor_stuck", "identical readings for 0.8 s")
    # exactly stale_s after the last reading it still counts as arriving: stuck
    assert watch.fault(1.75) == ("sensor_stuck", "identical readings for 1.8 s")
    assert watch.fault(1.8) == ("sensor_stale", "no valid reading for 1.1 s")  # then silent


def test_stuck_is_off_with_stuck_s_zero() -> None:
    watch = SensorWatch("depth", SensorWatchConfig(stale_s=5.0, stuck_s=0.0), 0.0)
    for t in (0.0, 1.0, 2.0, 3.0):
        watch.offer(1.0, t)
    assert watch.fault(3.0) is None


@pytest.mark.parametrize(
    ("value", "problem"),
    [
        (0.0, ""),  # min_value itself is in range
        (10.0, ""),  # max_value itself is in range
        (-0.01, "out of range [0.0, 10.0]: [-0.01]"),
        (10.01, "out of range [0.0, 10.0]: [10.01]"),
        (math.inf, "out of range [0.0, 10.0]: [inf]"),
        (math.nan, "NaN reading"),
    ],
)
def test_a_reading_is_valid_within_min_value_to_max_value(value: float, problem: str) -> None:
    watch = SensorWatch("depth", SensorWatchConfig(min_value=0.0, max_value=10.0), 0.0)
    watch.offer(value, 0.5)
    assert watch.last_invalid == problem
    fault = watch.fault(1.6)
    expected_kind = "sensor_invalid" if problem else "sensor_stale"
    assert fault is not None and fault[0] == expected_kind
    if problem:
        assert fault[1] == f"{problem} for 1.6 s"


def test_nan_ranges_are_legal_only_where_allowed() -> None:
    config = SensorWatchConfig(min_value=0.0, max_value=50.0)
    sonar = SensorWatch("sonar", config, 0.0, nan_allowed=True)
    sonar.offer((math.nan, 1.0, math.nan), 0.5)
    assert sonar.last_invalid == "" and sonar.fault(1.0) is None
    sonar.offer((math.nan, 1.0, 60.0), 0.6)
    assert sonar.last_invalid == "out of range [0.0, 50.0]: [1.0, 60.0]"
    strict = SensorWatch("ping1d", config, 0.0)
    strict.offer((math.nan, 1.0), 0.5)
    assert strict.last_invalid == "NaN reading"


def test_a_heartbeat_gap_of_exactly_gap_s_is_a_reboot_sign_and_repeats_are_ignored() -> None:
    watch = RebootWatch(1.5)
    watch.heartbeat(10.0)
    watch.heartbeat(10.0)  # the same HEARTBEAT again
    watch.heartbeat(11.0)
    assert not watch.rebooted
    watch.heartbeat(12.5)  # exactly gap_s after the last
    assert watch.sign == "heartbeat gap 1.5 s"
    watch.clear(12.5)  # a HEARTBEAT at the sign's own time explains it
    assert not watch.rebooted
    later = RebootWatch(1.5)
    later.heartbeat(10.0)
    later.heartbeat(11.0)
    later.heartbeat(10.5)  # out of order: older than the last, ignored
    later.heartbeat(12.4)  # 1.4 s after 11.0: no gap
    assert not later.rebooted


# -- the turn test: which SERVO_OUTPUT_RAW is a turn sample ---------------------------------------
def _turn(yaw: float = 0.15, forward: float = 0.0, lateral: float = 0.0) -> dict[str, float]:
    """Motors 1-4 of a yaw (and cross) command, verticals neutral."""
    mixes = zip(_YAW_F, _FORWARD_F, _LATERAL_F, strict=True)
    pwm = [1500.0 + 400.0 * (y * yaw + f * forward + s * lateral) for y, f, s in mixes]
    return {f"servo{i + 1}_raw": p for i, p in enumerate(pwm)} | {
        "servo5_raw": 1500.0,
        "servo6_raw": 1500.0,
    }


_YAW_F, _FORWARD_F, _LATERAL_F = (1, -1, -1, 1), (-1, -1, 1, 1), (1, -1, 1, -1)


def _samples(
    config: ThrusterWatchConfig,
    fields: dict[str, float],
    rate_deg_s: float,
    *,
    servo_at: float = 10.0,
    before_at: float = 9.7,
    before_rate_deg_s: float | None = None,
) -> int:
    """Turn samples from one SERVO_OUTPUT_RAW after a steady turn seen at 9.7 s and 10 s."""
    watch = ThrusterWatch(config)
    before = rate_deg_s if before_rate_deg_s is None else before_rate_deg_s
    watch.offer_attitude(attitude(0.0, before), before_at)
    watch.offer_servo(fields, servo_at - 0.4)  # the same effort for the look-back
    watch.offer_attitude(attitude(0.0, rate_deg_s), 10.0)
    watch.offer_servo(fields, servo_at)
    return watch.turn_samples


RATE = 60.0  # deg/s: a healthy turn for effort 0.15 (207 · sqrt(0.15 - 0.086) ≈ 52)


def test_one_steady_pure_turn_is_one_sample() -> None:
    assert _samples(ThrusterWatchConfig(), _turn(), RATE) == 1


@pytest.mark.parametrize("bound", ["yaw_effort_min", "yaw_effort_max"])
def test_the_yaw_effort_band_includes_its_ends(bound: str) -> None:
    fields = _turn(0.2)
    effort = efforts(servo_pwm(fields))["yaw"]
    config = ThrusterWatchConfig(**{bound: effort})
    assert _samples(config, fields, RATE) == 1
    outside = _turn(0.2 + (0.01 if bound == "yaw_effort_max" else -0.01))
    assert _samples(config, outside, RATE) == 0


@pytest.mark.parametrize("axis", ["forward", "lateral"])
def test_cross_effort_up_to_yaw_cross_max_is_still_a_pure_turn(axis: str) -> None:
    fields = _turn(**{axis: 0.02})
    cross = abs(efforts(servo_pwm(fields))[axis])
    assert _samples(ThrusterWatchConfig(yaw_cross_max=cross), fields, RATE) == 1
    assert _samples(ThrusterWatchConfig(yaw_cross_max=cross * 0.99), fields, RATE) == 0


def test_an_attitude_up_to_a_quarter_second_old_is_now() -> None:
    assert _samples(ThrusterWatchConfig(), _turn(), RATE, servo_at=10.25) == 1
    assert _samples(ThrusterWatchConfig(), _turn(), RATE, servo_at=10.26) == 0


def test_the_steady_check_looks_back_0_3_s() -> None:
    assert _samples(ThrusterWatchConfig(), _turn(), RATE, before_at=10.0 - 0.3) == 1
    assert _samples(ThrusterWatchConfig(), _turn(), RATE, before_at=9.8) == 0  # too recent


def test_a_rate_change_of_exactly_yaw_steady_deg_s_is_steady() -> None:
    change = math.degrees(math.radians(RATE) - math.radians(RATE - 4.0))
    config = ThrusterWatchConfig(yaw_steady_deg_s=change)
    assert _samples(config, _turn(), RATE, before_rate_deg_s=RATE - 4.0) == 1
    assert _samples(config, _turn(), RATE, before_rate_deg_s=RATE - 4.1) == 0


def test_a_turn_slower_than_yaw_rate_min_is_no_sample() -> None:
    assert _samples(ThrusterWatchConfig(), _turn(), 5.0) == 0  # 5 < 8 deg/s
    assert _samples(ThrusterWatchConfig(), _turn(), -RATE) == 0  # against the effort
    at_min = math.degrees(math.radians(9.0))
    assert _samples(ThrusterWatchConfig(yaw_rate_min_deg_s=at_min), _turn(), 9.0) == 1


def test_after_a_detection_no_more_turn_samples_are_taken() -> None:
    watch = _judged(QUICK, [(0.0, 0.0, -6.0), (0.2, 0.2, -6.0)])
    assert watch.fault() is not None
    watch.offer_attitude(attitude(0.0, RATE), 9.7)
    watch.offer_attitude(attitude(0.0, RATE), 10.0)
    watch.offer_servo(_turn(), 10.0)
    assert watch.turn_samples == 0


def _slow_turns(config: ThrusterWatchConfig, t0: float, rate: float) -> ThrusterWatch:
    watch = ThrusterWatch(config)
    for i in range(config.yaw_samples):
        t = t0 + i
        watch.offer_attitude(attitude(0.0, rate), t - 0.3)
        watch.offer_servo(_turn(), t - 0.4)  # the same effort for the look-back
        watch.offer_attitude(attitude(0.0, rate), t)
        watch.offer_servo(_turn(), t)
    return watch


def test_slow_turns_late_in_a_long_run_are_still_a_dead_horizontal() -> None:
    found = _slow_turns(ThrusterWatchConfig(), 500.0, 30.0).fault()
    assert found is not None and found[0] == "horizontal"


def test_an_authority_of_exactly_yaw_authority_min_is_healthy() -> None:
    config = ThrusterWatchConfig()
    rate = 40.0
    yaw = efforts(servo_pwm(_turn()))["yaw"]
    expected = config.yaw_rate_gain_deg_s * math.sqrt(abs(yaw) - config.yaw_dead_band)
    authority = math.degrees(math.radians(rate)) * 1.0 / expected
    at = ThrusterWatchConfig(yaw_authority_min=authority)
    assert _slow_turns(at, 10.0, rate).fault() is None
    assert _slow_turns(at, 10.0, rate * 0.99).fault() is not None


# -- what the supervisor publishes ----------------------------------------------------------------
def _depth_at(rig: Rig, t: float, depth_m: float) -> None:
    rig.feed(t)
    rig.bus.publish(Topics.DEPTH, DepthReading(t, depth_m, 1.1e5, 15.0, "bar30"))
    rig.sup.check(t)


def test_the_status_names_the_faults_the_counts_and_the_mission() -> None:
    config = SafetyConfig.model_validate({"reactions": {"depth_limit": {"reaction": "pause_hold"}}})
    rig = Rig(config)
    status = rig.bus.queue(Topics.SAFETY, "test", 100)
    for t in (0.0, 0.25, 0.5):
        _depth_at(rig, t, 1.0)
    _depth_at(rig, 0.75, 3.0)  # exactly max_depth_m: not beyond it
    assert ("depth_limit", "depth") not in rig.sup.active
    _depth_at(rig, 1.0, 3.25)
    _depth_at(rig, 1.25, 3.5)
    assert rig.sup.active[("depth_limit", "depth")].detail == "3.50 m"  # the latest reading
    _depth_at(rig, 1.5, 1.0)
    _depth_at(rig, 1.75, 3.25)  # a second episode
    published = []
    while (msg := status.poll()) is not None:
        published.append(msg)
    assert [s.stamp for s in published] == [0.0, 1.0, 1.5, 1.75]  # on changes, else once a second
    last = published[-1]
    assert (last.active, last.counts) == (("depth_limit:depth",), {"depth_limit": 2})
    now = rig.sup.status(1.75)
    assert now == SafetyStatus(
        1.75,
        "neutral",
        True,
        False,
        ("depth_limit:depth",),
        {"depth_limit": 2},
        ThrusterCheck(0, None, 0.0, 0),  # no telemetry: no turn judged, no roll counted
    )
    cleared = [e for e in rig.sup.events if not e.active]
    assert [(e.stamp, e.fault) for e in cleared] == [(1.5, "depth_limit")]


def test_a_quiet_supervisor_publishes_its_status_once_a_second() -> None:
    rig = Rig()
    status = rig.bus.queue(Topics.SAFETY, "test", 100)
    for t in (0.0, 0.25, 0.5, 0.75, 1.0, 1.25, 1.75, 2.0):
        rig.feed(t)
        rig.sup.check(t)
    stamps = []
    while (msg := status.poll()) is not None:
        stamps.append(msg.stamp)
    assert stamps == [0.0, 1.0, 2.0]  # exactly a second after the last one, each time


def test_a_leak_is_reported_by_the_autopilot() -> None:
    rig = Rig()
    rig.run(0.0, 0.2)
    leak = {"onboard_control_sensors_enabled_extended": LEAK_BIT}
    rig.bus.publish(Topics.TELEMETRY, MavlinkTelemetry(0.22, "SYS_STATUS", leak))
    rig.run(0.25, 0.25)
    assert [(e.fault, e.source, e.detail) for e in rig.sup.events] == [
        ("leak", "autopilot", "SYS_STATUS reports a leak")
    ]


def test_without_expect_mode_a_mode_change_is_not_judged() -> None:
    rig = Rig(SafetyConfig(expect_mode=False))
    rig.run(0.0, 1.0)
    rig.link.beat(3.0, armed=True, custom_mode=19)  # a gap, armed, MANUAL
    rig.sup.check(3.0)
    assert not [e for e in rig.sup.events if e.fault == "autopilot_reset"]


def test_sonar_beams_without_an_echo_are_no_fault() -> None:
    rig = Rig()
    nan_beams = (0.82, math.nan, 0.82, math.nan, 0.82)
    for i in range(100):  # 5 s of scans with NaN (no echo) beams: past any stale_s
        t = i * 0.05
        rig.feed(t, sonar=nan_beams)
        rig.sup.check(t)
    assert not rig.sup.events


# -- the wall check's edges: each window and each limit at exactly its value ---------------------
def _wall(d: float, now: float = 10.0) -> SonarScan:
    return SonarScan(now, ANGLES, (d,) * 5, (1.0,) * 5)


def test_a_swing_exactly_wall_turn_window_s_after_the_mission_turned_is_still_excused() -> None:
    c = SafetyConfig(wall_hold_s=0.0)
    watch = WallWatch(c)
    watch.mission_turning(10.0 - c.wall_turn_window_s)
    watch.heading(9.0, 0.0)
    watch.heading(10.0, c.wall_turn_deg + 10.0)
    assert watch.check(10.0, _wall(0.40), None) is None


def test_exactly_wall_turn_window_s_after_the_corner_turn_only_wall_corner_m_counts() -> None:
    c = SafetyConfig(wall_hold_s=0.0)
    d = (c.wall_corner_m + c.min_wall_distance_m) / 2  # between the two limits
    watch = WallWatch(c)
    watch.mission_cornering(10.0 - c.wall_turn_window_s)
    assert watch.check(10.0, _wall(d), None) is None
    assert WallWatch(c).check(10.0, _wall(d), None) is not None  # without the corner: a fault


def test_a_wall_at_exactly_min_wall_distance_m_starts_no_episode() -> None:
    c = SafetyConfig(wall_hold_s=0.0)
    assert WallWatch(c).check(10.0, _wall(c.min_wall_distance_m), None) is None


def test_a_reading_at_exactly_the_clear_level_ends_an_episode() -> None:
    c = SafetyConfig(wall_hold_s=0.0)
    watch = WallWatch(c)
    assert watch.check(10.0, _wall(0.40), None) is not None
    clear = c.min_wall_distance_m + c.wall_clear_margin_m
    assert watch.check(10.1, _wall(clear, 10.1), None) is None
