"""The pilot watch and the reboot watch, with plain numbers."""

from __future__ import annotations

import pytest

from rovapp.lifecycle.config import TakeoverConfig
from rovapp.lifecycle.takeover import PilotWatch
from rovapp.safety.watch import RebootWatch

CHANNELS = {"surge": 5, "sway": 6, "heave": 3, "yaw": 4}


def frame(ch3: int = 1500, ch4: int = 1500, ch5: int = 1500, ch6: int = 1500) -> list[int]:
    values = [65535] * 18
    values[2], values[3], values[4], values[5] = ch3, ch4, ch5, ch6
    return values


def sample(ch3: int = 1500, ch4: int = 1500, ch5: int = 1500, ch6: int = 1500) -> dict[str, float]:
    return {
        "chan1_raw": 1500,
        "chan2_raw": 1500,
        "chan3_raw": ch3,
        "chan4_raw": ch4,
        "chan5_raw": ch5,
        "chan6_raw": ch6,
    }


def watch(**kw: object) -> PilotWatch:
    return PilotWatch(TakeoverConfig.model_validate(kw), CHANNELS)


def test_our_own_values_are_never_a_pilot() -> None:
    w = watch()
    for i in range(50):
        w.sent(frame(ch5=1500 + 4 * i, ch4=1540), i * 0.02)
        # the autopilot reports a value we sent a few frames ago (latency), within tolerance
        assert w.offer(sample(ch5=1500 + 4 * max(0, i - 3) + 19, ch4=1540), i * 0.02) is None
    assert w.pilot_samples == 0 and not w.suspect(1.0)


def test_two_pilot_samples_within_the_window_confirm_naming_the_strongest_input() -> None:
    w = watch()
    w.sent(frame(ch5=1580, ch4=1540), 0.0)
    assert w.offer(sample(ch5=1660, ch4=1500), 0.04) is None  # first: suspect, not yet
    assert w.suspect(0.05)
    assert w.offer(sample(ch5=1660, ch4=1500), 0.08) == "ch5=1660"
    assert w.pilot_samples == 2


def test_a_lone_sample_lapses_after_the_window() -> None:
    w = watch(confirm_window_s=0.25)
    w.sent(frame(ch5=1580), 0.0)
    w.offer(sample(ch5=1700), 0.1)
    assert w.suspect(0.35)
    assert not w.suspect(0.36)
    assert w.lapsed == 1
    assert w.offer(sample(ch5=1700), 0.5) is None  # a fresh suspicion, not a confirmation


@pytest.mark.parametrize("samples", [1, 3])
def test_confirm_samples_is_the_count_needed(samples: int) -> None:
    w = watch(confirm_samples=samples)
    w.sent(frame(ch5=1580), 0.0)
    results = [w.offer(sample(ch5=1700), 0.01 * (i + 1)) for i in range(samples)]
    assert results[-1] == "ch5=1700" and all(r is None for r in results[:-1])


def test_a_centred_stick_against_our_drive_is_a_pilot_and_says_so() -> None:
    w = watch(confirm_samples=1)
    w.sent(frame(ch5=1600), 0.0)
    assert w.offer(sample(ch5=1500), 0.04) == "ch5=1500 (centred: a GCS joystick at rest)"
    assert w.neutral_interference == 1


def test_a_centred_stick_while_we_send_neutral_is_nothing() -> None:
    w = watch(confirm_samples=1)
    w.sent(frame(), 0.0)
    assert w.offer(sample(), 0.04) is None


def test_frames_older_than_the_history_do_not_count() -> None:
    w = watch(history_s=0.5, confirm_samples=1)
    w.sent(frame(ch5=1700), 0.0)
    w.sent(frame(ch5=1600), 0.6)
    assert w.offer(sample(ch5=1700), 0.62) == "ch5=1700"


def test_releases_and_no_value_fields_are_ignored() -> None:
    w = watch(confirm_samples=1)
    assert w.offer(sample(ch5=1700), 0.0) is None  # nothing sent yet: nothing to compare
    w.sent(frame(ch3=0, ch4=0, ch5=0, ch6=0), 0.0)  # a release is not "ours"
    assert w.offer(sample(ch5=1700), 0.01) is None
    w.sent(frame(ch5=1600), 0.02)
    assert w.offer(sample(ch5=65535, ch4=0), 0.03) is None


def test_reset_forgets_frames_and_the_confirmation() -> None:
    w = watch(confirm_samples=1)
    w.sent(frame(ch5=1600), 0.0)
    assert w.offer(sample(ch5=1700), 0.01)
    w.reset()
    assert w.confirmed is None and w.offer(sample(ch5=1700), 0.02) is None


def test_the_watch_counts_what_the_operator_sees() -> None:
    """samples / pilot_samples / neutral_interference / lapsed: the takeover's report."""
    w = watch(confirm_window_s=0.25)
    assert (w.samples, w.pilot_samples, w.neutral_interference, w.lapsed) == (0, 0, 0, 0)
    w.sent(frame(ch5=1600), 0.0)
    w.offer(sample(ch5=1600), 0.25)  # ours
    w.offer(sample(ch5=1500), 0.5)  # a centred stick: suspect
    w.offer(sample(ch5=1600), 1.0)  # ours again; the suspicion lapses
    w.offer(sample(ch5=1510), 1.25)  # centred again: a second suspicion
    assert not w.suspect(2.0)
    assert w.samples == 4 and w.pilot_samples == 2
    assert w.neutral_interference == 2 and w.lapsed == 2


def test_the_confirm_window_includes_its_end() -> None:
    w = watch(confirm_window_s=0.25)  # binary-exact times: no rounding at the boundary
    w.sent(frame(ch5=1580), 0.0)
    w.offer(sample(ch5=1700), 0.25)
    assert w.suspect(0.5)  # exactly confirm_window_s after: still waiting
    assert w.offer(sample(ch5=1700), 0.5) == "ch5=1700"  # and a second sample confirms


def test_a_clean_sample_after_the_window_ends_the_suspicion() -> None:
    w = watch(confirm_window_s=0.25)
    w.sent(frame(ch5=1580), 0.0)
    w.offer(sample(ch5=1700), 0.25)
    assert w.offer(sample(ch5=1580), 0.75) is None  # ours: the stale suspicion lapses here
    assert w.lapsed == 1 and not w.suspect(0.75)


def test_tolerance_and_history_include_their_boundaries() -> None:
    w = watch(tolerance_us=20, history_s=1.0, confirm_samples=1)
    w.sent(frame(ch5=1600), 0.0)
    w.sent(frame(ch5=1650), 1.0)  # the 0 s frame is exactly history_s old: still remembered
    assert w.offer(sample(ch5=1620), 1.0) is None  # 20 µs off the 0 s frame: ours
    assert w.offer(sample(ch5=1621), 1.0) == "ch5=1621"  # 21 µs off both: a pilot


def test_the_centred_detail_includes_its_boundary() -> None:
    w = watch(confirm_samples=1)
    w.sent(frame(ch5=1600), 0.0)
    assert w.offer(sample(ch5=1530), 0.04) == "ch5=1530 (centred: a GCS joystick at rest)"
    w = watch(confirm_samples=1)
    w.sent(frame(ch5=1600), 0.0)
    assert w.offer(sample(ch5=1469), 0.04) == "ch5=1469"  # 31 µs: a real input
    assert w.neutral_interference == 0


@pytest.mark.parametrize(
    ("pilot", "named"),
    [
        ({"ch4": 1200, "ch5": 1550}, "ch4=1200"),  # the strongest is below 1500
        ({"ch3": 1800, "ch6": 1450}, "ch3=1800"),  # ... on the lower channel number
    ],
)
def test_the_strongest_deviation_names_the_takeover(pilot: dict[str, int], named: str) -> None:
    w = watch(confirm_samples=1)
    w.sent(frame(ch3=1600, ch4=1600, ch5=1600, ch6=1600), 0.0)
    reported = {"ch3": 1600, "ch4": 1600, "ch5": 1600, "ch6": 1600} | pilot
    assert w.offer(sample(**reported), 0.04) == named


def test_a_channel_without_a_value_does_not_hide_the_others() -> None:
    w = watch(confirm_samples=1)
    w.sent(frame(ch5=1600), 0.0)
    # ch3 (the first channel rovapp drives) reports nothing; ch5 is a pilot's
    assert w.offer(sample(ch3=0, ch5=1750), 0.04) == "ch5=1750"


def test_reset_clears_a_pending_suspicion() -> None:
    w = watch()
    w.sent(frame(ch5=1600), 0.0)
    w.offer(sample(ch5=1700), 0.01)
    assert w.suspect(0.02)
    w.reset()
    assert not w.suspect(0.03)
    w.sent(frame(ch5=1600), 0.04)
    assert w.offer(sample(ch5=1700), 0.05) is None  # a fresh first sample, not the second


def test_reboot_watch_heartbeat_gap_and_boot_clock() -> None:
    r = RebootWatch(1.6)
    r.heartbeat(0.0)
    r.heartbeat(1.0)
    r.heartbeat(2.5)  # 1.5 s: a lost beat is not a reboot
    assert not r.rebooted
    r.heartbeat(4.2)  # 1.7 s
    assert r.rebooted and r.sign == "heartbeat gap 1.7 s"
    r.clear(4.2)  # a HEARTBEAT at 4.2 shows the vehicle as we left it
    assert not r.rebooted
    r.boot_time(90_000.0, 5.0)
    r.boot_time(89_500.0, 5.1)  # jitter, not a reboot
    assert not r.rebooted
    r.boot_time(120.0, 5.2)
    assert r.sign == "boot time went back"
    r.clear(5.0)  # an older HEARTBEAT explains nothing later
    assert r.rebooted
    r.clear()
    assert not r.rebooted


def test_a_nan_or_missing_channel_is_no_reading() -> None:
    w = watch(confirm_samples=1)
    w.sent(frame(ch5=1600), 0.0)
    assert w.offer(sample(ch5=1600) | {"chan4_raw": float("nan")}, 0.01) is None
    assert w.offer({"chan5_raw": 1600}, 0.02) is None
