"""Signing edges the main tests leave out, found by mutation testing (room ``signing``)."""

from __future__ import annotations

import time
from pathlib import Path
from types import SimpleNamespace

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from rovapp.safety.signing import (
    NEW_STREAM_WINDOW,
    SigningCounters,
    SigningKeyError,
    SigningMismatchError,
    VerifyingMAVLink,
    check_signing_mismatch,
    enable_signing,
    key_from_bytes,
    load_signing_key,
    make_signing,
    signing_timestamp,
    unsigned_hint,
)
from rovapp.vehicle.session import MavlinkSession


def _sessions(tx_signs: bool, rx_key: bytes | None) -> MavlinkSession:
    key = bytes(range(32))
    autopilot = MavlinkSession(source_system=255, source_component=191)
    if tx_signs:
        autopilot.enable_signing(key, link_id=1, timestamp=1000)
    ours = MavlinkSession(
        source_system=1, source_component=1, target_system=255, target_component=191
    )
    if rx_key is not None:
        ours.enable_signing(rx_key, link_id=2, timestamp=1000)
    ours.receive(autopilot.heartbeat(), 0.0)
    ours.receive(autopilot.heartbeat(), 0.1)
    return ours


def test_the_unsigned_hint_names_the_signed_frames_and_the_key_setting() -> None:
    unsigned = _sessions(tx_signs=True, rx_key=None)
    assert unsigned_hint(unsigned) == (
        "the autopilot signs its messages (2 signed frames seen) and ignores unsigned"
        " commands: set [vehicle] signing_key_file to its key"
    )
    assert unsigned_hint(_sessions(tx_signs=True, rx_key=bytes(range(32)))) == ""  # we sign
    assert unsigned_hint(_sessions(tx_signs=False, rx_key=None)) == ""  # nobody signs


# -- the key file's messages name the file (what an operator reads in journald) ---------------

KEY = bytes(range(32))


def test_a_key_file_error_names_the_file_and_what_is_refused(tmp_path: Path) -> None:
    missing = tmp_path / "nope.key"
    with pytest.raises(SigningKeyError) as err:
        load_signing_key(missing)
    assert str(err.value) == f"signing key file {missing}: not found"
    shared = tmp_path / "shared.key"
    shared.write_bytes(KEY)
    shared.chmod(0o640)
    with pytest.raises(SigningKeyError) as err:
        load_signing_key(shared)
    assert str(err.value) == (
        f"signing key file {shared} has mode 0640: group or others may read it;"
        f" refusing to start. Fix: chmod 600 {shared}"
    )
    empty = tmp_path / "empty.key"
    empty.write_bytes(b" \n")
    empty.chmod(0o600)
    with pytest.raises(SigningKeyError) as err:
        load_signing_key(empty)
    assert str(err.value) == f"signing key file {empty}: empty"
    with pytest.raises(SigningKeyError) as err:
        key_from_bytes(b"\n")
    assert str(err.value) == "signing key file key: empty"


def test_the_signing_timestamp_counts_10_us_ticks_since_2015() -> None:
    epoch = 1420070400  # 2015-01-01 00:00:00 UTC
    assert signing_timestamp(epoch + 1.5) == 150_000
    assert signing_timestamp(epoch + 86_400.0) == 8_640_000_000
    assert signing_timestamp(epoch) == 0
    assert signing_timestamp(epoch - 10.0) == 0  # a clock before 2015 (no RTC): not negative
    now = signing_timestamp()
    assert abs(now - (time.time() - epoch) * 100_000) < 10 * 100_000


def test_make_signing_takes_link_ids_0_to_255_and_says_what_is_wrong() -> None:
    for link_id in (0, 255):
        state = make_signing(KEY, link_id=link_id, timestamp=7, sign_outgoing=True)
        assert state.link_id == link_id
    for link_id in (-1, 256):
        with pytest.raises(ValueError, match="link id") as err:
            make_signing(KEY, link_id=link_id, timestamp=7, sign_outgoing=True)
        assert str(err.value) == f"MAVLink signing link id must be 0..255, got {link_id}"
    with pytest.raises(ValueError, match="key") as err:
        make_signing(KEY[:31], link_id=0, timestamp=7, sign_outgoing=True)
    assert str(err.value) == "MAVLink signing key must be 32 bytes, got 31"


@pytest.mark.parametrize("accept_unsigned", [False, True])
def test_enable_signing_loads_the_key_and_passes_the_settings(
    tmp_path: Path, accept_unsigned: bool
) -> None:
    key_file = tmp_path / "k.key"
    key_file.write_bytes(KEY)
    key_file.chmod(0o600)
    config = SimpleNamespace(
        signing_key_file=str(key_file), signing_link_id=7, signing_accept_unsigned=accept_unsigned
    )
    ours = MavlinkSession(
        source_system=1, source_component=1, target_system=255, target_component=191
    )
    enable_signing(ours, config)
    plain = MavlinkSession(source_system=255, source_component=191)
    got = ours.receive(plain.heartbeat(), 0.0)  # an unsigned autopilot frame
    assert len(got) == (1 if accept_unsigned else 0)
    assert ours.signing is not None and ours.signing.let_through == (1 if accept_unsigned else 0)
    assert ours.heartbeat()[10 + 9 + 2] == 7  # our link id opens the signature block


# -- VerifyingMAVLink: the C library's stream rules, state changed only by genuine frames -----


def _sender(link_id: int, timestamp: int, sysid: int = 1, compid: int = 1) -> mavlink.MAVLink:
    mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=compid)
    mav.signing.secret_key = KEY
    mav.signing.link_id = link_id
    mav.signing.timestamp = timestamp
    mav.signing.sign_outgoing = True
    return mav


def _frame(sender: mavlink.MAVLink) -> bytes:
    return bytes(sender.heartbeat_encode(6, 8, 0, 0, 4).pack(sender))


def _verifier(timestamp: int = 10_000_000, accept: tuple[int, ...] = ()) -> VerifyingMAVLink:
    state = make_signing(KEY, link_id=0, timestamp=timestamp, sign_outgoing=False)
    return VerifyingMAVLink(
        255, 190, signing=state, counters=SigningCounters(), accept_unsigned=accept
    )


def _kinds(rx: VerifyingMAVLink, frame: bytes) -> list[str]:
    return [m.get_type() for m in rx.parse_buffer(frame) or []]


def test_each_link_id_is_its_own_stream_and_a_step_back_is_a_replay() -> None:
    rx = _verifier()
    assert _kinds(rx, _frame(_sender(1, 10_000_000))) == ["HEARTBEAT"]
    # The same system on another link, with older timestamps: its own stream, accepted.
    assert _kinds(rx, _frame(_sender(2, 9_999_000))) == ["HEARTBEAT"]
    assert _kinds(rx, _frame(_sender(1, 10_000_000))) == ["BAD_DATA"]  # the same again
    assert _kinds(rx, _frame(_sender(1, 9_999_999))) == ["BAD_DATA"]  # one tick back
    assert _kinds(rx, _frame(_sender(1, 10_000_001))) == ["HEARTBEAT"]  # one tick on
    assert rx.counters.as_dict() == {
        "good": 3,
        "unsigned": 0,
        "bad_signature": 0,
        "replayed": 2,
        "stale": 0,
        "let_through": 0,
    }


def test_a_new_stream_may_start_exactly_one_minute_behind_not_more() -> None:
    rx = _verifier(timestamp=10_000_000)
    window = NEW_STREAM_WINDOW
    assert _kinds(rx, _frame(_sender(1, 10_000_000 - window))) == ["HEARTBEAT"]
    assert _kinds(rx, _frame(_sender(2, 10_000_000 - window - 1))) == ["BAD_DATA"]
    assert rx.counters.good == 1 and rx.counters.stale == 1


def test_every_let_through_frame_is_counted_and_a_plain_parser_lets_none_through() -> None:
    radio = mavlink.MAVLink(None, srcSystem=51, srcComponent=68)
    frame = bytes(radio.radio_status_encode(200, 180, 50, 40, 30, 0, 0).pack(radio))
    rx = _verifier(accept=(mavlink.MAVLINK_MSG_ID_RADIO_STATUS,))
    for _ in range(3):
        assert _kinds(rx, frame) == ["RADIO_STATUS"]
    assert rx.counters.let_through == 3 and rx.counters.rejected == 0
    # A plain pymavlink parser sharing the state (the session's sender) gets the same
    # callback: it is not a VerifyingMAVLink, so nothing unsigned passes there.
    plain = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    plain.robust_parsing = True
    plain.signing = rx.signing
    assert [m.get_type() for m in plain.parse_buffer(frame) or []] == ["BAD_DATA"]


# -- the start-up refusal: only when nothing passed for heartbeat_timeout_s --------------------


def _session(counters: SigningCounters | None, first: float | None, autopilot: object = None):
    return SimpleNamespace(signing=counters, first_rejected_at=first, autopilot=autopilot)


CONFIG = SimpleNamespace(heartbeat_timeout_s=5.0, signing_key_file="/etc/rovapp/mavlink.key")


def test_the_mismatch_is_raised_exactly_at_the_heartbeat_timeout() -> None:
    counters = SigningCounters(bad_signature=4)
    check_signing_mismatch(_session(counters, 10.0), 14.875, CONFIG)  # not yet
    with pytest.raises(SigningMismatchError) as err:
        check_signing_mismatch(_session(counters, 10.0), 15.0, CONFIG)
    assert str(err.value) == (
        "no autopilot frame passed the MAVLink signature check in 5.0 s (4 signed with another"
        " key): the autopilot signs with a different key;"
        " [vehicle] signing_key_file = '/etc/rovapp/mavlink.key'"
    )


@pytest.mark.parametrize(
    ("counters", "parts", "why"),
    [
        (
            SigningCounters(bad_signature=1, unsigned=2, replayed=3, stale=4),
            "1 signed with another key, 2 unsigned, 7 with old timestamps (replays?)",
            "the autopilot signs with a different key",
        ),
        (
            SigningCounters(unsigned=2, stale=1),
            "2 unsigned, 1 with old timestamps (replays?)",
            "the autopilot does not sign (set its key, or signing_accept_unsigned = true"
            " while migrating)",
        ),
        (
            SigningCounters(replayed=2),
            "2 with old timestamps (replays?)",
            "its signing timestamps went backwards",
        ),
    ],
)
def test_the_mismatch_says_what_was_seen_and_what_to_fix(
    counters: SigningCounters, parts: str, why: str
) -> None:
    with pytest.raises(SigningMismatchError) as err:
        check_signing_mismatch(_session(counters, 2.0), 9.5, CONFIG)
    assert str(err.value) == (
        f"no autopilot frame passed the MAVLink signature check in 7.5 s ({parts}): {why};"
        " [vehicle] signing_key_file = '/etc/rovapp/mavlink.key'"
    )


def test_no_mismatch_once_a_frame_passed_or_the_autopilot_is_known_or_nothing_failed() -> None:
    bad = SigningCounters(bad_signature=9)
    check_signing_mismatch(_session(SigningCounters(good=1, bad_signature=9), 0.0), 60.0, CONFIG)
    check_signing_mismatch(_session(bad, 0.0, autopilot=object()), 60.0, CONFIG)
    check_signing_mismatch(_session(bad, None), 60.0, CONFIG)  # nothing rejected yet
    check_signing_mismatch(_session(None, 0.0), 60.0, CONFIG)  # an unsigned session
    check_signing_mismatch(SimpleNamespace(autopilot=None), 60.0, CONFIG)  # a backend without
    check_signing_mismatch(SimpleNamespace(signing=bad, autopilot=None), 60.0, CONFIG)


def test_the_unsigned_hint_works_for_a_backend_without_signing_counters() -> None:
    other = SimpleNamespace(signed_frames_seen=3)  # a session type that never signs
    assert unsigned_hint(other).startswith("the autopilot signs its messages (3 signed frames")
    assert unsigned_hint(SimpleNamespace(signed_frames_seen=0)) == ""
