"""The dead-thruster detector on plain telemetry fields, and in the supervisor (no simulator)."""

from __future__ import annotations

import json
import math

import pytest
from pydantic import ValidationError

from rovapp.config import ConfigError, parse_config
from rovapp.messages import MavlinkTelemetry, SafetyStatus, ThrusterCheck, Topics
from rovapp.ops.encoding import builtin_topics, dumps, select_topics
from rovapp.ops.replay import from_jsonable
from rovapp.ops.status import format_status, status_snapshot
from rovapp.safety.config import Reaction, SafetyConfig, ThrusterWatchConfig
from rovapp.safety.thrusters import HORIZONTAL, ThrusterWatch, efforts
from rovapp.sim.autopilot.mixer import mix

from .test_supervisor import Rig

C = ThrusterWatchConfig()


def servo(
    *, roll: float = 0.0, yaw: float = 0.0, down: float = 0.0, forward: float = 0.0
) -> dict[str, float]:
    """SERVO_OUTPUT_RAW fields of ArduSub's mix (throttle > 0 is up, so ``down`` is -throttle)."""
    pwm = mix(roll, 0.0, yaw, -down, forward, 0.0)
    fields = {f"servo{i + 1}_raw": float(round(p)) for i, p in enumerate(pwm)}
    return fields | {f"servo{i}_raw": 0.0 for i in range(7, 17)}


def attitude(roll_deg: float = 0.0, rate_deg_s: float = 0.0) -> dict[str, float]:
    """ATTITUDE fields."""
    return {"roll": math.radians(roll_deg), "yawspeed": math.radians(rate_deg_s)}


def feed(
    watch: ThrusterWatch,
    t0: float,
    t1: float,
    servo_fields: dict[str, float],
    att: dict[str, float],
) -> float:
    """ATTITUDE at 10 Hz and SERVO_OUTPUT_RAW at 5 Hz from ``t0`` to ``t1``; returns the end."""
    t = t0
    i = 0
    while t <= t1 + 1e-9:
        watch.offer_attitude(att, t)
        if i % 2 == 0:
            watch.offer_servo(servo_fields, t)
        i += 1
        t = t0 + i * 0.1
    return t


def test_efforts_invert_the_vectored_mix() -> None:
    pwm = tuple(mix(0.1, 0.0, 0.15, -0.2, 0.05, -0.03))
    e = efforts(pwm)
    assert e["yaw"] == pytest.approx(0.15)
    assert e["forward"] == pytest.approx(0.05)
    assert e["lateral"] == pytest.approx(-0.03)
    assert e["roll"] == pytest.approx(0.1)
    assert e["down"] == pytest.approx(0.2)


def test_healthy_hover_and_turns_raise_nothing() -> None:
    watch = ThrusterWatch(C)
    t = feed(watch, 0.0, 30.0, servo(down=0.11), attitude(0.2))  # depth hold, level
    rate = C.yaw_rate_gain_deg_s * math.sqrt(0.15 - C.yaw_dead_band)
    t = feed(watch, t, t + 10.0, servo(yaw=0.15, down=0.11), attitude(0.1, rate))
    assert watch.fault() is None
    assert watch.turn_samples >= C.yaw_samples
    assert watch.lowest_authority == pytest.approx(1.0, abs=0.01)


@pytest.mark.parametrize(("roll_deg", "dead"), [(-5.5, "thruster5"), (5.5, "thruster6")])
def test_a_roll_held_against_the_roll_effort_is_a_dead_vertical(roll_deg: float, dead: str) -> None:
    watch = ThrusterWatch(C)
    t = feed(watch, 0.0, 5.0, servo(down=0.11), attitude())
    # The roll loop pushes back (effort opposite to the roll) and the roll stays.
    effort = -0.15 * math.copysign(1.0, roll_deg)
    rolled = servo(roll=effort, down=0.29)
    t = feed(watch, t, t + C.roll_hold_s - 0.3, rolled, attitude(roll_deg))
    assert watch.fault() is None  # not yet: roll_hold_s
    feed(watch, t, t + 0.5, rolled, attitude(roll_deg))
    found = watch.fault()
    assert found is not None and found[0] == dead


def test_a_roll_the_autopilot_does_not_fight_is_not_a_thruster() -> None:
    watch = ThrusterWatch(C)
    feed(watch, 0.0, 10.0, servo(down=0.11), attitude(-5.5))  # no roll effort: e.g. MANUAL
    assert watch.fault() is None


def test_a_swing_through_level_does_not_restart_the_roll_count() -> None:
    watch = ThrusterWatch(C)
    rolled = servo(roll=0.15, down=0.29)
    t = feed(watch, 0.0, 1.5, rolled, attitude(-5.5))
    t = feed(watch, t, t + 0.3, servo(down=0.2), attitude(-0.5))  # a depth change swings it
    feed(watch, t, t + 1.2, rolled, attitude(-5.5))
    assert watch.fault() is not None


def test_slow_turns_are_a_dead_horizontal_and_transients_are_ignored() -> None:
    watch = ThrusterWatch(C)
    rate = C.yaw_rate_gain_deg_s * math.sqrt(0.15 - C.yaw_dead_band)
    # Spinning up: the rate still changes by more than yaw_steady_deg_s per 0.3 s.
    t = 0.0
    for i in range(30):
        watch.offer_attitude(attitude(0.0, 0.3 * rate * i / 10), t)
        watch.offer_servo(servo(yaw=0.15), t)
        t += 0.1
    assert watch.turn_samples == 0
    # Turning while surging is not a pure turn.
    t = feed(watch, t, t + 3.0, servo(yaw=0.15, forward=0.1), attitude(0.0, 0.8 * rate))
    assert watch.turn_samples == 0
    feed(watch, t, t + 1.0, servo(yaw=0.15), attitude(0.0, 0.83 * rate))
    found = watch.fault()
    assert found is not None and found[0] == HORIZONTAL
    assert "authority 0.83" in found[1]


def test_the_yaw_band_must_be_ordered() -> None:
    with pytest.raises(ValidationError, match="yaw_dead_band < yaw_effort_min"):
        ThrusterWatchConfig(yaw_effort_min=0.05)
    with pytest.raises(ConfigError, match=r"safety\.thrusters"):
        parse_config({"safety": {"thrusters": {"yaw_effort_max": 0.08}}}, "config.toml")


async def test_supervisor_disarms_on_a_dead_thruster_and_counts_it() -> None:
    rig = Rig()
    t = 0.0
    status = []
    sub = rig.bus.queue(Topics.SAFETY, "test", 64)
    for i in range(120):  # 6 s: level for 1 s, then rolled against the roll loop
        t = i * 0.05
        rig.feed(t)
        rolled = t >= 1.0
        fields = attitude(-6.0 if rolled else 0.1)
        if i % 2 == 0:
            rig.bus.publish(Topics.TELEMETRY, MavlinkTelemetry(t, "ATTITUDE", fields))
        if i % 4 == 0:
            s = servo(roll=0.15, down=0.3) if rolled else servo(down=0.11)
            rig.bus.publish(Topics.TELEMETRY, MavlinkTelemetry(t, "SERVO_OUTPUT_RAW", s))
        rig.sup.check(t)
        await rig.sup.disarm_if_asked()  # what the safety.disarm task does
        while (msg := sub.poll()) is not None:
            status.append(msg)
    events = [e for e in rig.sup.events if e.fault == "thruster_fault"]
    assert [(e.source, e.reaction, e.active, e.count) for e in events] == [
        ("thruster5", "disarm", True, 1)
    ]
    assert 1.0 + C.roll_hold_s <= events[0].stamp <= 1.0 + C.roll_hold_s + 0.5
    assert rig.output.stops == 1 and rig.mission.aborted
    assert rig.sup.reaction() is Reaction.DISARM
    assert status[-1].counts.get("thruster_fault") == 1
    assert "thruster_fault:thruster5" in status[-1].active
    # `rovapp status` shows it, and the recorder's default topics ("*") include both topics.
    shown = format_status(status_snapshot(rig.bus, rig.clock, {}))
    assert "failsafes: thruster_fault 1" in shown
    assert "last failsafe: thruster_fault:thruster5 -> disarm (active) roll -6.0 deg" in shown
    # and how near each test came: the roll count reached the hold, no turn was judged
    check = status[-1].thrusters
    assert check is not None and check.turn_samples == 0 and check.lowest_yaw_authority is None
    assert check.highest_roll_s >= C.roll_hold_s
    assert "thruster check: 0 turn samples, lowest yaw authority - (no median yet)" in shown
    recorded = {t.name for t in select_topics(["*"], builtin_topics())}
    assert {Topics.FAILSAFE.name, Topics.SAFETY.name} <= recorded
    assert json.loads(dumps(events[0]))["fault"] == "thruster_fault"


def test_the_detector_can_be_switched_off() -> None:
    rig = Rig(SafetyConfig(thrusters=ThrusterWatchConfig(enabled=False)))
    assert rig.sup.thrusters is None
    assert rig.sup.status(0.0).thrusters is None
    assert "thruster check" not in format_status(status_snapshot(rig.bus, rig.clock, {}))


def test_the_status_carries_the_detector_margins_and_they_survive_a_recording() -> None:
    """`rovapp status` (and the recording) show how near a healthy turn came to firing."""
    rig = Rig()
    sub = rig.bus.queue(Topics.SAFETY, "test", 64)
    for kind, t, fields in _turn_sequence():
        name = "ATTITUDE" if kind == "attitude" else "SERVO_OUTPUT_RAW"
        rig.bus.publish(Topics.TELEMETRY, MavlinkTelemetry(100.0 + t, name, fields))
        rig.feed(100.0 + t)
        rig.sup.check(100.0 + t)
    watch = rig.sup.thrusters
    assert watch is not None and watch.turn_samples >= C.yaw_samples
    last = None
    while (msg := sub.poll()) is not None:
        last = msg
    assert last is not None and last.thrusters is not None  # published once a second
    assert 0 < last.thrusters.turn_samples <= watch.turn_samples
    assert last.thrusters.lowest_yaw_authority == pytest.approx(1.0, abs=0.01)
    now = rig.sup.status(110.0).thrusters
    assert now is not None and now.turn_samples == watch.turn_samples
    shown = format_status(status_snapshot(rig.bus, rig.clock, {}))
    shown_samples = last.thrusters.turn_samples  # the status shows what was published
    assert f"thruster check: {shown_samples} turn samples, lowest yaw authority 1.0" in shown
    assert from_jsonable(SafetyStatus, json.loads(dumps(last))) == last


# -- whose time: the autopilot's clock, not the arrival stamps --------------------------------
def _turn_sequence() -> list[tuple[str, float, dict[str, float]]]:
    """A spin-up and a steady healthy turn as the autopilot sends them: (kind, time, fields).

    ATTITUDE at 10 Hz with ``time_boot_ms``, SERVO_OUTPUT_RAW at 5 Hz with ``time_usec``; the
    effort steps up at 2 s and the rate follows it within ~1 s.
    """
    steady = C.yaw_rate_gain_deg_s * math.sqrt(0.15 - C.yaw_dead_band)
    out: list[tuple[str, float, dict[str, float]]] = []
    for i in range(100):
        t = 0.1 * i
        rate = 0.0 if t < 2.0 else steady * min(1.0, (t - 2.0) / 1.0)
        out.append(("attitude", t, attitude(0.0, rate) | {"time_boot_ms": 1000.0 * t}))
        if i % 2 == 0:
            fields = servo(yaw=0.15 if t >= 2.0 else 0.0)
            out.append(("servo", t, fields | {"time_usec": 1e6 * t}))
    return out


def _deliver(arrival: list[float]) -> ThrusterWatch:
    watch = ThrusterWatch(C)
    for (kind, _, fields), stamp in zip(_turn_sequence(), arrival, strict=True):
        if kind == "attitude":
            watch.offer_attitude(fields, stamp)
        else:
            watch.offer_servo(fields, stamp)
    return watch


def test_samples_are_judged_on_the_autopilot_clock_whatever_the_arrival() -> None:
    """A busy host reads messages in bursts: the same turn must give the same judgement."""
    sent = [t for _, t, _ in _turn_sequence()]
    even = _deliver([100.0 + t for t in sent])
    # Read in bursts every 0.7 s (a stalled event loop), each burst stamped within 1 ms.
    bursts = [100.0 + 0.7 * math.ceil(t / 0.7) + 1e-4 * i for i, t in enumerate(sent)]
    bursty = _deliver(bursts)
    assert even.turn_samples >= C.yaw_samples
    assert (bursty.turn_samples, bursty.lowest_authority) == (
        even.turn_samples,
        even.lowest_authority,
    )
    assert even.lowest_authority == pytest.approx(1.0, abs=0.01)
    assert bursty.fault() is None


def test_servo_time_usec_wraps_onto_the_attitude_clock() -> None:
    """time_usec is 32 bits (71.6 min): past the wrap the samples still pair."""
    wrap = 2**32 / 1e6
    watch = ThrusterWatch(C)
    rate = C.yaw_rate_gain_deg_s * math.sqrt(0.15 - C.yaw_dead_band)
    for i in range(40):
        t = 5000.0 + 0.1 * i
        watch.offer_attitude(attitude(0.0, rate) | {"time_boot_ms": 1000.0 * t}, 0.0)
        if i % 2 == 0:
            usec = 1e6 * (t - wrap)  # what a wrapped uint32 reads
            watch.offer_servo(servo(yaw=0.15) | {"time_usec": usec}, 0.0)
    assert watch.turn_samples >= C.yaw_samples
    assert watch.untimed == 0


def test_a_message_without_its_clock_is_left_out_and_counted() -> None:
    watch = ThrusterWatch(C)
    watch.offer_attitude(attitude() | {"time_boot_ms": 1000.0}, 5.0)
    watch.offer_servo(servo(yaw=0.15), 5.0)  # no time_usec: cannot be placed on that clock
    watch.offer_attitude(attitude(), 5.1)
    assert watch.untimed == 2


def test_an_autopilot_reboot_forgets_the_samples_before_it() -> None:
    """The clock going back means a reboot: a turn before it does not pair with one after."""
    watch = ThrusterWatch(C)
    rate = C.yaw_rate_gain_deg_s * math.sqrt(0.15 - C.yaw_dead_band)
    watch.offer_attitude(attitude(0.0, rate) | {"time_boot_ms": 600_000.0}, 0.0)
    watch.offer_servo(servo(yaw=0.15) | {"time_usec": 600_000_000.0}, 0.0)
    watch.offer_attitude(attitude(0.0, rate) | {"time_boot_ms": 1000.0}, 1.0)
    # After the reboot the look-back is empty: no sample from one servo message.
    watch.offer_servo(servo(yaw=0.15) | {"time_usec": 1_000_000.0}, 1.0)
    assert watch.turn_samples == 0


# -- the steady-effort rule: a turn sampled only while its effort held -------------------------
@pytest.mark.parametrize(("step", "samples"), [(0.02, 1), (-0.02, 1), (0.08, 0), (-0.08, 0)])
def test_an_effort_that_moved_in_the_look_back_is_no_turn_sample(step: float, samples: int) -> None:
    """A rate is judged against the effort that made it: not one that just changed."""
    rate = C.yaw_rate_gain_deg_s * math.sqrt(0.15 - C.yaw_dead_band)
    watch = ThrusterWatch(C)
    watch.offer_attitude(attitude(0.0, rate), 9.6)
    watch.offer_servo(servo(yaw=0.15 - step), 9.6)
    watch.offer_attitude(attitude(0.0, rate), 10.0)
    watch.offer_servo(servo(yaw=0.15), 10.0)
    assert watch.turn_samples == samples


def test_the_effort_steadiness_bound_is_inclusive() -> None:
    rate = C.yaw_rate_gain_deg_s * math.sqrt(0.15 - C.yaw_dead_band)
    a, b = servo(yaw=0.19), servo(yaw=0.15)
    moved = abs(efforts(tuple(a.values())[:6])["yaw"] - efforts(tuple(b.values())[:6])["yaw"])
    for bound, samples in ((moved, 1), (moved * 0.99, 0)):
        watch = ThrusterWatch(ThrusterWatchConfig(yaw_effort_steady=bound))
        watch.offer_attitude(attitude(0.0, rate), 9.6)
        watch.offer_servo(a, 9.6)
        watch.offer_attitude(attitude(0.0, rate), 10.0)
        watch.offer_servo(b, 10.0)
        assert watch.turn_samples == samples


def _speeding_up(watch: ThrusterWatch, first: float, then: float, rate: float) -> None:
    watch.offer_attitude(attitude(0.0, rate), 9.6)
    watch.offer_servo(servo(yaw=first), 9.6)
    watch.offer_attitude(attitude(0.0, rate), 10.0)
    watch.offer_servo(servo(yaw=then), 10.0)


def test_a_turn_still_speeding_up_is_judged_against_the_effort_it_began_with() -> None:
    """The rate lags the effort: 0.13 -> 0.15 at 0.13's model rate is a healthy turn (1.0)."""
    first = _yaw_of(servo(yaw=0.13))
    rate = C.yaw_rate_gain_deg_s * math.sqrt(first - C.yaw_dead_band)
    watch = ThrusterWatch(C)
    _speeding_up(watch, 0.13, 0.15, rate)
    assert watch.turn_samples == 1
    assert watch._authority[-1][1] == pytest.approx(1.0)  # against 0.15's model: 0.85


@pytest.mark.parametrize("first", [0.08, -0.13])
def test_a_look_back_from_the_dead_band_or_the_other_way_is_no_turn_sample(first: float) -> None:
    """From the dead band (the fair comparison's false alarm: 0.08 -> 0.107) the model has no
    rate to judge against; an effort the other way is a reversal, not a turn (even where a
    loose ``yaw_effort_steady`` lets it through)."""
    watch = ThrusterWatch(ThrusterWatchConfig(yaw_effort_steady=0.5))
    _speeding_up(watch, first, 0.107 if first > 0 else 0.12, 24.0)
    assert watch.turn_samples == 0


def _yaw_of(fields: dict[str, float]) -> float:
    return efforts(tuple(fields.values())[:6])["yaw"]


def test_a_look_back_of_exactly_its_length_is_a_turn_sample() -> None:
    """An effort exactly 0.3 s back (on the autopilot's microsecond clock) begins the look-back."""
    watch = ThrusterWatch(C)
    for t in (9.7, 10.0):
        watch.offer_attitude(attitude(0.0, _rate()) | {"time_boot_ms": 1000.0 * t}, 0.0)
        watch.offer_servo(servo(yaw=0.15) | {"time_usec": round(1e6 * t)}, 0.0)
    assert watch.turn_samples == 1


def test_a_look_back_whose_smallest_effort_is_the_dead_band_itself_is_no_turn_sample() -> None:
    """Its model rate is 0: nothing to judge against (and no division by it)."""
    first = _yaw_of(servo(yaw=0.13))
    watch = ThrusterWatch(ThrusterWatchConfig(yaw_dead_band=first, yaw_effort_min=0.14))
    _speeding_up(watch, 0.13, 0.15, 24.0)
    assert watch.turn_samples == 0


def test_the_published_check_before_any_median() -> None:
    """No median yet: ``None``, not ``inf``; every field in its place."""
    watch = ThrusterWatch(C)
    watch.offer_attitude(attitude() | {"time_boot_ms": 1000.0}, 0.0)
    watch.offer_servo(servo(yaw=0.15), 0.0)  # no time_usec on the autopilot's clock: untimed
    watch.highest_roll_s = 0.5
    assert watch.check() == ThrusterCheck(0, None, 0.5, 1)


# -- the edges of the clock and of the median (mutation survivors) -----------------------------
def _rate() -> float:
    return C.yaw_rate_gain_deg_s * math.sqrt(0.15 - C.yaw_dead_band)


def _timed_turn(watch: ThrusterWatch, t: float, usec: float | None = None) -> None:
    """One ATTITUDE and one SERVO_OUTPUT_RAW of a healthy turn at autopilot time ``t``."""
    watch.offer_attitude(attitude(0.0, _rate()) | {"time_boot_ms": 1000.0 * t}, 0.0)
    watch.offer_servo(servo(yaw=0.15) | {"time_usec": 1e6 * t if usec is None else usec}, 0.0)


@pytest.mark.parametrize("t", [3000.0, 8000.0])
def test_the_usec_unwrap_is_right_with_and_without_a_wrap(t: float) -> None:
    wrap = 2**32 / 1e6
    watch = ThrusterWatch(C)
    for i in range(10):
        now = t + 0.2 * i
        usec = 1e6 * (now - wrap * math.floor(now / wrap))  # what the uint32 reads
        _timed_turn(watch, now, usec)
    assert watch.turn_samples >= C.yaw_samples


def test_the_servo_time_is_microseconds_exactly() -> None:
    """0.2505 s after the attitude is too old (0.25 s), on a clock read in whole microseconds."""
    watch = ThrusterWatch(C)
    watch.offer_attitude(attitude(0.0, _rate()) | {"time_boot_ms": 999_700.0}, 0.0)
    watch.offer_servo(servo(yaw=0.15) | {"time_usec": 999_600_000.0}, 0.0)
    watch.offer_attitude(attitude(0.0, _rate()) | {"time_boot_ms": 1_000_000.0}, 0.0)
    watch.offer_servo(servo(yaw=0.15) | {"time_usec": 1_000_250_500.0}, 0.0)
    assert watch.turn_samples == 0
    watch.offer_attitude(attitude(0.0, _rate()) | {"time_boot_ms": 1_000_300.0}, 0.0)
    watch.offer_servo(servo(yaw=0.15) | {"time_usec": 1_000_549_000.0}, 0.0)
    assert watch.turn_samples == 1


@pytest.mark.parametrize(("back_s", "kept"), [(1.0, True), (1.5, False), (5.0, False)])
def test_a_clock_up_to_a_second_back_is_a_late_message_not_a_reboot(
    back_s: float, kept: bool
) -> None:
    watch = ThrusterWatch(C)
    watch.offer_servo(servo(yaw=0.15) | {"time_usec": 20e6}, 0.0)  # the look-back's effort
    watch.offer_attitude(attitude(0.0, _rate()) | {"time_boot_ms": 20_100.0}, 0.0)
    watch.offer_attitude(attitude(0.0, _rate()) | {"time_boot_ms": 20_500.0}, 0.0)
    late = 20.5 - back_s
    watch.offer_servo(servo(yaw=0.15) | {"time_usec": 1e6 * late}, 0.0)
    # The servo at 20.5 s pairs with the 20.5 s attitude only if nothing was forgotten.
    watch.offer_servo(servo(yaw=0.15) | {"time_usec": 20.5e6}, 0.0)
    assert watch.turn_samples == (1 if kept else 0)
    if not kept and back_s > 4:
        # After a reboot the clock goes on from the new time, not from the old latest one.
        _timed_turn(watch, late + 0.5)
        _timed_turn(watch, late + 1.0)
        assert watch.turn_samples == 1


def test_the_first_effort_has_no_look_back_and_is_no_sample() -> None:
    watch = ThrusterWatch(C)
    watch.offer_attitude(attitude(0.0, _rate()), 9.6)
    watch.offer_attitude(attitude(0.0, _rate()), 10.0)
    watch.offer_servo(servo(yaw=0.15), 10.0)
    assert watch.turn_samples == 0


def test_an_effort_before_any_attitude_is_no_sample() -> None:
    watch = ThrusterWatch(C)
    watch.offer_servo(servo(yaw=0.15), 10.0)
    watch.offer_servo(servo(yaw=0.15), 10.4)
    assert watch.turn_samples == 0 and watch.fault() is None


def test_the_effort_look_back_starts_exactly_0_3_s_back() -> None:
    watch = ThrusterWatch(C)
    watch.offer_attitude(attitude(0.0, _rate()), 9.7)
    watch.offer_servo(servo(yaw=0.15), 9.7)
    watch.offer_attitude(attitude(0.0, _rate()), 10.0)
    watch.offer_servo(servo(yaw=0.15), 10.0)
    assert watch.turn_samples == 1


def _authorities(config: ThrusterWatchConfig, values: list[float]) -> ThrusterWatch:
    """Turn samples whose measured/expected rates are ``values``, 1 s apart."""
    watch = ThrusterWatch(config)
    expected = config.yaw_rate_gain_deg_s * math.sqrt(0.15 - config.yaw_dead_band)
    for i, a in enumerate(values):
        t = 10.0 + i
        watch.offer_servo(servo(yaw=0.15), t - 0.4)  # the look-back's effort, no sample itself
        watch.offer_attitude(attitude(0.0, a * expected), t - 0.3)
        watch.offer_attitude(attitude(0.0, a * expected), t)
        watch.offer_servo(servo(yaw=0.15), t)
    return watch


def test_the_median_is_of_the_last_yaw_samples_only() -> None:
    """Three healthy turns, then two slow ones: the last three's median (0.8) is a fault."""
    found = _authorities(C, [1.0, 1.0, 1.0, 0.8, 0.8]).fault()
    assert found is not None and found[0] == HORIZONTAL


def test_one_yaw_sample_is_judged_alone() -> None:
    one = ThrusterWatchConfig(yaw_samples=1)
    assert _authorities(one, [1.0]).fault() is None
    found = _authorities(one, [1.0, 0.9]).fault()  # 0.9 < 0.92 on its own
    assert found is not None


def test_a_turn_sample_exactly_yaw_window_s_old_still_counts() -> None:
    """Two slow turns 60 s apart (yaw_window_s) form the median of two: a fault."""
    config = ThrusterWatchConfig(yaw_samples=2)
    expected = config.yaw_rate_gain_deg_s * math.sqrt(0.15 - config.yaw_dead_band)
    watch = ThrusterWatch(config)
    for t in (10.0, 10.0 + config.yaw_window_s):
        watch.offer_servo(servo(yaw=0.15), t - 0.4)  # the look-back's effort, no sample itself
        watch.offer_attitude(attitude(0.0, 0.5 * expected), t - 0.3)
        watch.offer_attitude(attitude(0.0, 0.5 * expected), t)
        watch.offer_servo(servo(yaw=0.15), t)
    assert watch.turn_samples == 2
    assert watch.fault() is not None
