"""The MAVLink session's parser and encoders at their boundaries, decoded by pymavlink.

What each outgoing frame carries field by field (as the autopilot decodes it), the input limits
of every encoder (exactly at the limit, one past it), the link-up timeouts at exactly their
value, which received frames update the autopilot state, and the counters the link's status
reports (``received``, ``bad_frames``, ``foreign``, ``skipped``).
"""

from __future__ import annotations

import math
from typing import Any

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from rovapp.vehicle.session import (
    AutopilotState,
    MavlinkSession,
    SkippedFrame,
    frame_message_id,
    message_id,
    mode_name,
    mode_number,
    numeric_fields,
)


def decode(data: bytes) -> list[Any]:
    parser = mavlink.MAVLink(None, 1, 1)
    parser.robust_parsing = True
    return [m for m in parser.parse_buffer(data) or [] if m.get_type() != "BAD_DATA"]


def one(data: bytes) -> Any:
    (msg,) = decode(data)
    return msg


def autopilot(sysid: int = 1, compid: int = 1) -> Any:
    return mavlink.MAVLink(None, srcSystem=sysid, srcComponent=compid)


def heartbeat(ap: Any, *, kind: int = mavlink.MAV_TYPE_SUBMARINE, base: int = 81) -> bytes:
    return bytes(ap.heartbeat_encode(kind, 3, base, 19, 3, 3).pack(ap))


def test_mode_names_and_numbers() -> None:
    assert mode_name(19) == "MANUAL" and mode_name(21) == "SURFTRAK" and mode_name(5) == "MODE_5"
    assert mode_number("surftrak") == 21 and mode_number("Manual") == 19
    with pytest.raises(ValueError, match=r"^unknown ArduSub mode") as err:
        mode_number("loiter")
    assert str(err.value).startswith("unknown ArduSub mode 'loiter' (known: STABILIZE, ACRO,")
    assert str(err.value).endswith("MOTOR_DETECT, SURFTRAK)")
    assert message_id("heartbeat") == 0 and message_id("ATTITUDE") == 30
    with pytest.raises(ValueError, match=r"^unknown MAVLink message 'NOPE'$"):
        message_id("NOPE")
    state = AutopilotState(1.0, True, 2, 209, 4)
    assert state.mode == "ALT_HOLD"


def test_frame_message_id_reads_both_header_layouts_at_their_minimum_length() -> None:
    v2 = bytes([0xFD, 0, 0, 0, 0, 1, 1, 0x34, 0x12, 0x05])
    assert frame_message_id(v2) == 0x051234  # 24-bit id, little endian
    assert frame_message_id(bytearray(v2)) == 0x051234
    assert frame_message_id(v2[:9]) is None
    v1 = bytes([0xFE, 0, 0, 1, 1, 77])
    assert frame_message_id(v1) == 77
    assert frame_message_id(v1[:5]) is None
    assert frame_message_id(bytes([0x00] * 12)) is None
    assert frame_message_id(bytes([0xFE] + [0] * 3 + [9, 200])) == 200  # v1 with 6 bytes
    skipped = SkippedFrame(253)
    assert skipped.msg_id == 253 and skipped.get_type() == "SKIPPED"


def test_numeric_fields_keep_numbers_only() -> None:
    ap = autopilot()
    text = one(bytes(ap.statustext_encode(4, b"hello").pack(ap)))
    assert numeric_fields(text) == {"severity": 4.0, "id": 0.0, "chunk_seq": 0.0}
    att = one(bytes(ap.attitude_encode(7, 0.5, -0.25, 1.0, 0.0, 0.0, 0.0).pack(ap)))
    fields = numeric_fields(att)
    assert fields["time_boot_ms"] == 7.0 and fields["pitch"] == -0.25
    assert all(isinstance(v, float) for v in fields.values())
    servo = one(bytes(ap.servo_output_raw_encode(1, 0, *([1500] * 16)).pack(ap)))
    assert numeric_fields(servo)["servo1_raw"] == 1500.0


def test_numeric_fields_spell_array_items_as_name_index() -> None:
    ap = autopilot()
    cells = [4100, 4050, 4075] + [65535] * 7  # three cells reported, the rest not
    battery = ap.battery_status_encode(0, 0, 0, 2500, cells, -150, 1200, 3400, 87)
    fields = numeric_fields(one(bytes(battery.pack(ap))))
    assert [fields[f"voltages[{i}]"] for i in range(10)] == [float(v) for v in cells]
    assert "voltages" not in fields  # the list itself is not a number
    assert fields["current_battery"] == -150.0 and fields["battery_remaining"] == 87.0
    assert all(type(v) is float for v in fields.values())
    assert fields["voltages_ext[0]"] == 0.0  # the extension array, zero-filled on the wire


def test_received_frames_are_counted_by_kind_and_only_ours_update_the_state() -> None:
    session = MavlinkSession()
    ours, gcs, other_comp = autopilot(), autopilot(255, 190), autopilot(1, 194)
    assert session.receive(heartbeat(gcs), 1.0) == []
    assert session.receive(heartbeat(other_comp), 1.0) == []
    assert (session.received, session.foreign, session.last_rx) == (2, 2, None)
    assert session.autopilot is None
    # Our autopilot's non-submarine HEARTBEAT (say a camera's type) is passed on, not state.
    got = session.receive(heartbeat(ours, kind=mavlink.MAV_TYPE_CAMERA), 2.0)
    assert [m.get_type() for m in got] == ["HEARTBEAT"] and session.autopilot is None
    assert session.last_rx == 2.0
    session.receive(heartbeat(ours, base=209), 3.0)
    assert session.autopilot == AutopilotState(3.0, True, 19, 209, 3)
    session.receive(heartbeat(ours, base=81), 4.0)
    assert session.autopilot is not None and session.autopilot.armed is False
    assert session.autopilot.base_mode == 81 and session.autopilot.stamp == 4.0
    assert (session.received, session.foreign, session.bad_frames, session.skipped) == (
        5,
        2,
        0,
        0,
    )
    broken = bytearray(heartbeat(ours))
    broken[-1] ^= 0xFF
    assert session.receive(bytes(broken), 5.0) == []
    assert session.bad_frames == 1 and session.received == 5 and session.last_rx == 4.0
    assert session.first_rejected_at is None  # unsigned: no signature rejected anything


def test_link_up_at_exactly_the_timeouts() -> None:
    session = MavlinkSession(heartbeat_timeout_s=2.0, silence_timeout_s=0.5)
    session.receive(heartbeat(autopilot()), 8.0)
    assert session.link_up(8.5) and not session.link_up(8.5 + 1e-9)
    att = autopilot()
    for t in (8.5, 9.0, 9.5, 10.0):
        session.receive(bytes(att.attitude_encode(0, 0.0, 0.0, 0.0, 0, 0, 0).pack(att)), t)
    assert session.link_up(10.0) and not session.link_up(10.0 + 1e-9)  # heartbeat: 2.0 s old
    plain = MavlinkSession(heartbeat_timeout_s=2.0)
    plain.receive(heartbeat(autopilot()), 8.0)
    assert plain.link_up(10.0) and not plain.link_up(10.001)


def test_acks_for_us_and_for_everyone() -> None:
    session = MavlinkSession(source_system=255, source_component=191)
    ap = autopilot()

    def ack(system: int, component: int) -> Any:
        return one(bytes(ap.command_ack_encode(400, 0, 0, 0, system, component).pack(ap)))

    assert session.is_ack_for_us(ack(255, 191))
    assert session.is_ack_for_us(ack(0, 0)) and session.is_ack_for_us(ack(255, 0))
    assert session.is_ack_for_us(ack(0, 191))
    assert not session.is_ack_for_us(ack(255, 190)) and not session.is_ack_for_us(ack(254, 191))
    assert not session.is_ack_for_us(one(heartbeat(ap)))


def test_our_heartbeat_field_by_field() -> None:
    hb = one(MavlinkSession(source_system=250, source_component=158).heartbeat())
    assert (hb.get_srcSystem(), hb.get_srcComponent()) == (250, 158)
    assert (hb.type, hb.autopilot, hb.base_mode, hb.custom_mode) == (18, 8, 0, 0)
    assert (hb.system_status, hb.mavlink_version) == (mavlink.MAV_STATE_ACTIVE, 3)


@pytest.mark.parametrize("count", [8, 18])
def test_rc_override_takes_8_to_18_values_and_0_to_65535(count: int) -> None:
    session = MavlinkSession(target_system=3, target_component=7)
    values = [0] + [1500] * (count - 2) + [65535]
    msg = one(session.rc_override(values))
    raw = [getattr(msg, f"chan{i}_raw") for i in range(1, 19)]
    assert raw == values + [65535] * (18 - count)
    assert (msg.target_system, msg.target_component) == (3, 7)


@pytest.mark.parametrize(
    ("values", "match"),
    [
        ([1500] * 7, r"^need 8\.\.18 channel values, got 7$"),
        ([1500] * 19, r"^need 8\.\.18 channel values, got 19$"),
        ([1500] * 7 + [-1], r"^channel values must be 0\.\.65535, got \[1500"),
        ([65536] + [1500] * 7, r"^channel values must be 0\.\.65535, got \[65536"),
    ],
)
def test_rc_override_refuses_what_the_wire_cannot_carry(values: list[int], match: str) -> None:
    with pytest.raises(ValueError, match=match):
        MavlinkSession().rc_override(values)


def test_command_long_pads_seven_params_and_refuses_an_eighth_or_nan() -> None:
    session = MavlinkSession(target_system=2, target_component=4)
    msg = one(session.command_long(31000, (1, 2, 3, 4, 5, 6, 7), confirmation=3))
    assert [getattr(msg, f"param{i}") for i in range(1, 8)] == [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0]
    assert (msg.command, msg.confirmation, msg.target_system, msg.target_component) == (
        31000,
        3,
        2,
        4,
    )
    short = one(session.command_long(31000, (9,)))
    assert [getattr(short, f"param{i}") for i in range(1, 8)] == [9.0] + [0.0] * 6
    assert short.confirmation == 0
    with pytest.raises(ValueError, match=r"^COMMAND_LONG takes 7 parameters, got 8$"):
        session.command_long(31000, (0,) * 8)
    with pytest.raises(ValueError, match=r"^COMMAND_LONG parameters must not be NaN$"):
        session.command_long(31000, (0.0, math.nan))


def test_arm_disarm_set_mode_and_intervals_field_by_field() -> None:
    s = MavlinkSession()
    disarm = one(s.arm_disarm(False))
    assert (disarm.command, disarm.param1, disarm.param2, disarm.confirmation) == (400, 0, 0, 0)
    assert one(s.arm_disarm(True)).param2 == 0.0
    assert one(s.arm_disarm(False, force=True)).param2 == 21196.0
    mode = one(s.set_mode(21, confirmation=1))
    assert (mode.param1, mode.param2, mode.confirmation) == (1.0, 21.0, 1)
    assert one(s.set_mode(19)).confirmation == 0
    # 1e6 / 3 Hz = 333333.33 µs: rounded to the nearest µs, not truncated or scaled.
    interval = one(s.set_message_interval(30, 3.0, confirmation=2))
    assert (interval.param1, interval.param2, interval.confirmation) == (30.0, 333333.0, 2)
    assert one(s.set_message_interval(30, 1.5)).param2 == 666667.0
    assert one(s.set_message_interval(30, 1.5)).confirmation == 0


def test_motor_test_is_one_motor_at_a_pwm_in_board_order() -> None:
    msg = one(MavlinkSession().motor_test(3, 1620, timeout_s=0.5))
    assert msg.command == mavlink.MAV_CMD_DO_MOTOR_TEST
    params = [getattr(msg, f"param{i}") for i in range(1, 8)]
    assert params == [3.0, float(mavlink.MOTOR_TEST_THROTTLE_PWM), 1620.0, 0.5, 0.0, 2.0, 0.0]
    assert one(MavlinkSession().motor_test(1, 1500)).param4 == 1.0  # default 1 s


@pytest.mark.parametrize("name", ["R", "RC_OVERRIDE_TIME", "A234567890123456"])
def test_param_request_read_by_name(name: str) -> None:
    msg = one(MavlinkSession(target_system=1, target_component=1).param_request_read(name))
    assert msg.param_id == name and msg.param_index == -1
    assert (msg.target_system, msg.target_component) == (1, 1)


@pytest.mark.parametrize("name", ["", "A2345678901234567", "TIEFE_Ä"])
def test_param_request_read_refuses_names_the_autopilot_cannot_have(name: str) -> None:
    with pytest.raises(ValueError, match=r"^parameter names are 1\.\.16 ASCII characters, got "):
        MavlinkSession().param_request_read(name)


def test_manual_control_carries_the_axes_and_no_buttons() -> None:
    msg = one(MavlinkSession(target_system=1).manual_control(-1000, 250, 500, 1000))
    assert (msg.target, msg.x, msg.y, msg.z, msg.r, msg.buttons) == (1, -1000, 250, 500, 1000, 0)


def test_repr_says_who_talks_to_whom_and_what_was_seen() -> None:
    session = MavlinkSession(source_system=250, source_component=158)
    assert repr(session) == "<MavlinkSession 250/158 -> 1/1 [no heartbeat] rx=0 bad=0>"
    broken = bytearray(heartbeat(autopilot()))
    broken[-1] ^= 0xFF
    session.receive(bytes(broken) + heartbeat(autopilot(), base=209), 1.0)
    assert repr(session) == "<MavlinkSession 250/158 -> 1/1 [MANUAL armed=True] rx=1 bad=1>"


def test_an_unsigned_session_reports_no_signing() -> None:
    session = MavlinkSession()
    assert session.signs is False and session.signing is None
    assert session.signed_frames_seen == 0


KEY = bytes(range(32))


def signed_autopilot(timestamp: int = 5000) -> MavlinkSession:
    ap = MavlinkSession(
        source_system=1, source_component=1, target_system=255, target_component=191
    )
    ap.enable_signing(KEY, link_id=7, timestamp=timestamp)
    return ap


def test_a_signing_session_signs_with_its_link_id_and_timestamp() -> None:
    ours = MavlinkSession()
    ours.enable_signing(KEY, link_id=9, timestamp=123_456)
    assert ours.signs is True and ours.signing is not None
    frame = ours.heartbeat()
    assert frame[2] & 0x01  # incompat flag: signed
    block = frame[-13:]  # link id, 48-bit timestamp, 48-bit signature
    assert block[0] == 9
    assert int.from_bytes(block[1:7], "little") >= 123_456
    # The autopilot with the same key accepts it.
    ap = signed_autopilot()
    assert [m.get_type() for m in ap.receive(frame, 1.0)] == ["HEARTBEAT"]


def test_a_signing_session_rejects_unsigned_frames_and_remembers_the_first() -> None:
    ours = MavlinkSession()
    ours.enable_signing(KEY, link_id=1, timestamp=1000)
    ap_plain = autopilot()
    assert ours.receive(heartbeat(ap_plain), 5.0) == []
    assert ours.receive(heartbeat(ap_plain), 6.0) == []
    assert ours.bad_frames == 2 and ours.first_rejected_at == 5.0
    assert ours.signing is not None and ours.signing.unsigned == 2 and ours.autopilot is None
    tx = signed_autopilot()._tx
    got = ours.receive(bytes(tx.heartbeat_encode(12, 3, 209, 19, 4, 3).pack(tx)), 7.0)
    assert [m.get_type() for m in got] == ["HEARTBEAT"] and ours.autopilot is not None
    assert ours.signed_frames_seen == 1 and ours.first_rejected_at == 5.0
    # RADIO_STATUS from the telemetry radio is accepted unsigned, as ArduPilot does.
    radio = autopilot(51, 68)
    frame = bytes(radio.radio_status_encode(200, 190, 50, 20, 15, 0, 0).pack(radio))
    assert ours.receive(frame, 8.0) == [] and ours.foreign == 1 and ours.bad_frames == 2


def test_accept_unsigned_lets_every_unsigned_frame_through() -> None:
    ours = MavlinkSession()
    ours.enable_signing(KEY, link_id=1, timestamp=1000, accept_unsigned=True)
    assert [m.get_type() for m in ours.receive(heartbeat(autopilot()), 5.0)] == ["HEARTBEAT"]
    assert ours.bad_frames == 0 and ours.first_rejected_at is None
    assert ours.signing is not None and ours.signing.let_through == 1


def test_the_default_heartbeat_timeout_is_three_seconds() -> None:
    session = MavlinkSession()
    session.receive(heartbeat(autopilot()), 10.0)
    assert session.link_up(13.0) and not session.link_up(13.001)


def test_a_foreign_frame_does_not_hide_the_rest_of_its_datagram() -> None:
    session = MavlinkSession(decode=["ATTITUDE"])
    ours, gcs = autopilot(), autopilot(255, 190)
    broken = bytearray(heartbeat(ours))
    broken[-1] ^= 0xFF
    vibration = bytes(ours.vibration_encode(0, 0.1, 0.1, 0.1, 0, 0, 0).pack(ours))
    datagram = heartbeat(gcs) + bytes(broken) + vibration + heartbeat(ours, base=209)
    got = session.receive(datagram, 1.0)
    assert [m.get_type() for m in got] == ["HEARTBEAT"]
    assert session.autopilot is not None and session.autopilot.armed
    assert (session.foreign, session.bad_frames, session.skipped, session.received) == (
        1,
        1,
        1,
        2,
    )
