"""The SITL harness works, and the firmware facts the lifecycle tests rely on still hold.

These assert ArduSub's behaviour as measured (ArduSub 4.7.0-dev SITL), so that a firmware or
harness change that breaks our understanding fails here rather than as a puzzling lifecycle
test failure. Bounds are a few times the measured values (wall-clock receipt times jitter by up
to ~150 ms on a loaded machine), never close to the alternative behaviour they rule out.
"""

from __future__ import annotations

import time

import pytest

from rovapp.testing_sitl import (
    ARDUSUB_MODES,
    CHANNEL_FORWARD,
    NEUTRAL_PWM,
    GcsPilot,
    Observer,
    OverrideClient,
    Sample,
    SitlProcess,
    StatusText,
    manual_control_pwm,
)

pytestmark = pytest.mark.timeout(60)

NEUTRAL4 = {3: NEUTRAL_PWM, 4: NEUTRAL_PWM, 5: NEUTRAL_PWM, 6: NEUTRAL_PWM}
#: A hold with a different value on every rovapp channel (throttle, yaw, forward, lateral).
HOLD4 = {3: 1550, 4: 1450, 5: 1600, 6: 1550}
#: HOLD4 through the MANUAL-mode vectored mixer (servo1..6).
HOLD4_SERVOS = (1400, 1400, 1700, 1500, 1450, 1450)
NEUTRAL_SERVOS = (NEUTRAL_PWM,) * 6
PILOT_X = 800
PILOT_PWM = manual_control_pwm(PILOT_X)  # 1660 at the default joystick gain 0.5


def rovapp_channels(sample: Sample) -> tuple[int, ...]:
    """RC_CHANNELS 3..6 of a sample."""
    return sample.values[2:6]


def arm(pilot: GcsPilot, observer: Observer) -> None:
    pilot.arm()
    observer.wait_heartbeat(lambda hb: hb.armed, timeout=3.0, what="armed HEARTBEAT")


def hold_until_applied(app: OverrideClient, observer: Observer, channels: dict[int, int]) -> None:
    """Start holding ``channels`` and wait until RC_CHANNELS shows them."""
    since = time.time()
    app.hold(channels)
    want = tuple(channels.get(c, NEUTRAL_PWM) for c in (3, 4, 5, 6))
    observer.wait_rc(lambda s: rovapp_channels(s) == want, since=since, timeout=2.0)


def test_boot_heartbeat_streams_per_link(
    sitl: SitlProcess, observer: Observer, pilot: GcsPilot
) -> None:
    assert sitl.running
    assert len(set(sitl.ports)) == 3
    hb = observer.wait_heartbeat(timeout=3.0)
    assert hb.custom_mode == ARDUSUB_MODES["MANUAL"]
    assert not hb.armed
    assert observer.get_param("RC_OVERRIDE_TIME") == pytest.approx(3.0)

    # SET_MESSAGE_INTERVAL acts on the asking link only: a client that asked nothing keeps 2 Hz.
    with Observer(sitl.ports.serial0, rate_hz=0) as quiet:
        observer.wait_for(
            lambda: len(observer.rc_channels(since=time.time() - 0.5)) >= 20,
            timeout=5.0,
            what="RC_CHANNELS at 50 Hz",
        )
        start = time.time()
        time.sleep(2.0)
        fast = len(observer.rc_channels(since=start))
        slow = len(quiet.rc_channels(since=start))
    assert 80 <= fast <= 110, fast
    assert 2 <= slow <= 6, slow

    # The pilot's GCS HEARTBEAT (sysid 255 compid 190, MAV_TYPE_GCS) is forwarded to other links.
    observer.wait_for(
        lambda: any(h[1:] == (255, 190, 6) for h in observer.foreign_heartbeats()),
        timeout=3.0,
        what="the pilot's forwarded HEARTBEAT",
    )


@pytest.mark.parametrize("value", [0, NEUTRAL_PWM], ids=["release-0", "neutral-1500"])
def test_release_frame_neutral_at_once_with_rc_receiver(
    override_client: OverrideClient, observer: Observer, pilot: GcsPilot, value: int
) -> None:
    """Default SITL (its simulated receiver sends 1500): 0 and 1500 both neutralise at once."""
    arm(pilot, observer)
    hold_until_applied(override_client, observer, HOLD4)
    observer.wait_servo(lambda s: s.values == HOLD4_SERVOS, timeout=1.0)

    released = override_client.release(value=value)
    first = observer.wait_rc(
        lambda s: rovapp_channels(s) == (NEUTRAL_PWM,) * 4, since=released, timeout=0.5
    )
    observer.wait_servo(lambda s: s.values == NEUTRAL_SERVOS, since=released, timeout=0.5)
    time.sleep(1.0)
    after = observer.rc_channels(since=first.t)
    assert len(after) >= 30
    assert all(rovapp_channels(s) == (NEUTRAL_PWM,) * 4 for s in after)
    assert all(s.values == NEUTRAL_SERVOS for s in observer.servo_outputs(since=first.t + 0.1))


def test_no_frame_holds_until_rc_override_time(
    override_client: OverrideClient, observer: Observer, pilot: GcsPilot
) -> None:
    """Just stopping: ArduSub holds the last override for RC_OVERRIDE_TIME (3 s)."""
    arm(pilot, observer)
    hold_until_applied(override_client, observer, HOLD4)
    # Sometimes (2 runs in 5) the firmware dropped the override right after it first showed,
    # and with no frame after that the channels stayed neutral; so hold a second and stop only
    # once the last half second showed the override throughout.
    steady = time.time() + 1.0
    observer.wait_rc(lambda s: s.t >= steady, since=steady, timeout=3.0, what="1 s of hold")
    recent = observer.rc_channels(since=steady - 0.5)
    assert recent and all(rovapp_channels(s) == (1550, 1450, 1600, 1550) for s in recent)
    override_client.stop_sending()
    last = override_client.last_sent_at
    assert last is not None

    back = observer.wait_rc(
        lambda s: rovapp_channels(s) == (NEUTRAL_PWM,) * 4, since=last, timeout=5.0
    )
    held = [s for s in observer.rc_channels(since=last, until=back.t) if s is not back]
    assert 2.7 <= back.t - last <= 3.5
    assert all(s.values[2:6] == (1550, 1450, 1600, 1550) for s in held)


@pytest.mark.parametrize("sitl", [{"SIM_RC_FAIL": 1}], ids=["no-rc-receiver"], indirect=True)
def test_release_zero_without_receiver_keeps_last_value_then_failsafe(
    sitl: SitlProcess, override_client: OverrideClient, observer: Observer, pilot: GcsPilot
) -> None:
    """No RC receiver from boot (as on a BlueROV2 driven from the surface).

    A 0 "release" hands the channel back to a receiver that never existed: ArduSub keeps the
    last override for RC_OVERRIDE_TIME, then the pilot-input failsafe neutralises and disarms.
    """
    assert observer.get_param("SIM_RC_FAIL") == 1
    hold_until_applied(override_client, observer, NEUTRAL4)  # input before arming
    arm(pilot, observer)
    hold_until_applied(override_client, observer, HOLD4)

    released = override_client.release(value=0)
    back = observer.wait_rc(
        lambda s: rovapp_channels(s) == (NEUTRAL_PWM,) * 4, since=released, timeout=5.0
    )
    assert 2.7 <= back.t - released <= 3.5
    held = [s for s in observer.rc_channels(since=released, until=back.t) if s is not back]
    assert len(held) > 100
    assert all(rovapp_channels(s) == (1550, 1450, 1600, 1550) for s in held)
    observer.wait_for(
        lambda: "Lost manual control" in {s.text for s in observer.statustexts(since=released)},
        timeout=1.0,
        what="pilot-input failsafe",
    )
    observer.wait_heartbeat(lambda hb: not hb.armed, since=released, timeout=2.5)


@pytest.mark.parametrize("sitl", [{"SIM_RC_FAIL": 1}], ids=["no-rc-receiver"], indirect=True)
def test_neutral_frame_without_receiver_neutral_at_once(
    sitl: SitlProcess, override_client: OverrideClient, observer: Observer, pilot: GcsPilot
) -> None:
    """No RC receiver: a 1500 frame neutralises at once (the failsafe still disarms at 3 s)."""
    hold_until_applied(override_client, observer, NEUTRAL4)
    arm(pilot, observer)
    hold_until_applied(override_client, observer, HOLD4)

    released = override_client.release(value=NEUTRAL_PWM)
    first = observer.wait_rc(
        lambda s: rovapp_channels(s) == (NEUTRAL_PWM,) * 4, since=released, timeout=0.5
    )
    observer.wait_servo(lambda s: s.values == NEUTRAL_SERVOS, since=released, timeout=0.5)
    time.sleep(1.0)
    assert all(rovapp_channels(s) == (NEUTRAL_PWM,) * 4 for s in observer.rc_channels(first.t))


def test_pilot_and_app_both_applied_then_pilot_alone(
    override_client: OverrideClient, observer: Observer, pilot: GcsPilot
) -> None:
    """Last writer wins: RC_CHANNELS alternates; once the app yields, only the pilot's value."""
    arm(pilot, observer)
    hold_until_applied(override_client, observer, {**NEUTRAL4, CHANNEL_FORWARD: 1600})

    pilot.manual_control(x=PILOT_X)
    observer.wait_for(lambda: pilot.first_input_at is not None, timeout=1.0)
    first_input = pilot.first_input_at
    assert first_input is not None
    seen = observer.wait_rc(
        lambda s: s.channel(CHANNEL_FORWARD) == PILOT_PWM, since=first_input, timeout=1.0
    )
    assert seen.t - first_input < 0.5  # measured 5-103 ms
    time.sleep(2.0)
    window = observer.rc_channels(since=first_input + 0.3)
    pilot_share = sum(s.channel(CHANNEL_FORWARD) == PILOT_PWM for s in window) / len(window)
    app_share = sum(s.channel(CHANNEL_FORWARD) == 1600 for s in window) / len(window)
    assert pilot_share + app_share == pytest.approx(1.0)
    assert 0.1 <= pilot_share <= 0.8, pilot_share  # measured 0.17-0.62, mean ~0.4

    released = override_client.release()
    time.sleep(1.0)
    after = observer.rc_channels(since=released + 0.15)  # measured: all pilot's after <= 37 ms
    assert len(after) >= 30
    assert all(s.channel(CHANNEL_FORWARD) == PILOT_PWM for s in after)


def test_centred_stick_fights_the_app(
    override_client: OverrideClient, observer: Observer, pilot: GcsPilot
) -> None:
    """A neutral MANUAL_CONTROL (x=y=r=0, z=500) is applied too: 1500 appears in RC_CHANNELS."""
    arm(pilot, observer)
    hold_until_applied(override_client, observer, {**NEUTRAL4, CHANNEL_FORWARD: 1600})
    start = time.time()
    pilot.manual_control(0, 0, 500, 0)
    assert pilot.first_input_at is None  # a centred stick is not "input" for the pilot record
    time.sleep(2.0)
    window = observer.rc_channels(since=start + 0.3)
    neutral_share = sum(s.channel(CHANNEL_FORWARD) == NEUTRAL_PWM for s in window) / len(window)
    assert 0.1 <= neutral_share <= 0.8, neutral_share  # measured 0.31-0.49


def test_pilot_mode_change_and_disarm_reach_the_app_link(
    override_client: OverrideClient, observer: Observer, pilot: GcsPilot
) -> None:
    """A mode change is in the next HEARTBEAT at once; a disarm only at the 1 Hz HEARTBEAT."""
    arm(pilot, observer)
    for mode in ("STABILIZE", "MANUAL"):
        ack = pilot.set_mode(mode)
        hb = override_client.wait_heartbeat(
            lambda hb, m=mode: hb.mode == m, since=ack.sent_at, timeout=2.0
        )
        assert hb.t - ack.sent_at < 0.3  # measured 0.4-6 ms: an extra HEARTBEAT on the change

    ack = pilot.disarm()

    def disarming() -> list[StatusText]:
        texts = override_client.statustexts(since=ack.sent_at)
        return [s for s in texts if s.text == "Disarming motors"]

    override_client.wait_for(lambda: bool(disarming()), timeout=1.0, what="Disarming motors")
    hb = override_client.wait_heartbeat(lambda hb: not hb.armed, since=ack.sent_at, timeout=2.0)
    assert disarming()[0].t - ack.sent_at < 0.3  # measured 5-7 ms
    assert hb.t - ack.sent_at < 1.3  # measured 0.19-0.97 s: the regular 1 Hz HEARTBEAT
