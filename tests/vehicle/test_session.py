"""The sans-I/O session core against the contract: identity, parsing, addressing, encoding."""

from __future__ import annotations

from typing import Any

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from rovapp.vehicle.fakes import ARDUSUB_CONSOLE_BANNER, encode_recorded
from rovapp.vehicle.session import MavlinkSession, message_id, mode_name, mode_number


def decode(data: bytes) -> list[Any]:
    parser = mavlink.MAVLink(None, 1, 1)
    parser.robust_parsing = True
    return [m for m in parser.parse_buffer(data) or [] if m.get_type() != "BAD_DATA"]


def test_heartbeat_is_an_onboard_computer_from_the_gcs_id() -> None:
    session = MavlinkSession()
    (hb,) = decode(session.heartbeat())
    assert (hb.get_srcSystem(), hb.get_srcComponent()) == (255, 191)
    assert hb.type == mavlink.MAV_TYPE_ONBOARD_CONTROLLER
    assert hb.autopilot == mavlink.MAV_AUTOPILOT_INVALID
    assert hb.get_msgbuf()[0] == 0xFD  # MAVLink 2, as every frame ArduSub sent


def test_rc_override_addresses_the_autopilot_and_pads_untouched() -> None:
    session = MavlinkSession()
    (msg,) = decode(session.rc_override([65535, 65535, 1400, 1500, 1700, 1600, 65535, 65535]))
    assert (msg.target_system, msg.target_component) == (1, 1)
    assert msg.get_srcSystem() == 255
    assert [msg.chan3_raw, msg.chan4_raw, msg.chan5_raw, msg.chan6_raw] == [1400, 1500, 1700, 1600]
    assert msg.chan1_raw == msg.chan8_raw == msg.chan18_raw == 65535
    with pytest.raises(ValueError, match=r"8\.\.18"):
        session.rc_override([1500] * 7)
    with pytest.raises(ValueError, match=r"0\.\.65535"):
        session.rc_override([70000] * 8)


def test_console_banner_is_counted_not_fatal(received: list[dict[str, Any]]) -> None:
    session = MavlinkSession()
    first_hb = next(r for r in received if r["type"] == "HEARTBEAT" and r["run"] == 1)
    frame = encode_recorded("HEARTBEAT", first_hb["fields"], (1, 1))
    out = session.receive(ARDUSUB_CONSOLE_BANNER + frame, now=0.01)
    assert [m.get_type() for m in out] == ["HEARTBEAT"]
    assert session.bad_frames >= 1
    assert session.autopilot is not None
    assert session.autopilot.mode == "MANUAL" and not session.autopilot.armed


def test_every_recorded_heartbeat_decodes_to_the_recorded_state(
    received: list[dict[str, Any]],
) -> None:
    session = MavlinkSession()
    beats = [r for r in received if r["type"] == "HEARTBEAT"]
    assert len(beats) > 300
    for rec in beats:
        session.receive(encode_recorded("HEARTBEAT", rec["fields"], tuple(rec["src"])), rec["t"])
        state = session.autopilot
        assert state is not None
        assert state.armed == (rec["fields"]["base_mode"] & 0x80 != 0)
        assert state.custom_mode == rec["fields"]["custom_mode"]
    seen = {mode_name(r["fields"]["custom_mode"]) for r in beats}
    assert {"MANUAL", "STABILIZE", "ALT_HOLD", "SURFTRAK", "POSHOLD"} <= seen
    assert not any(name.startswith("MODE_") for name in seen)


def test_frames_from_other_systems_are_ignored() -> None:
    session = MavlinkSession()
    other = mavlink.MAVLink(None, srcSystem=1, srcComponent=194)  # e.g. a BlueOS service
    frame = bytes(other.heartbeat_encode(12, 3, 209, 19, 4, 3).pack(other))
    assert session.receive(frame, 1.0) == []
    assert session.foreign == 1 and session.autopilot is None


def test_ack_must_be_addressed_to_us(received: list[dict[str, Any]]) -> None:
    ours = MavlinkSession(source_component=190)  # the probe's component: ACKs echo it
    theirs = MavlinkSession(source_component=191)
    acks = [r for r in received if r["type"] == "COMMAND_ACK"]
    assert acks
    for rec in acks:
        frame = encode_recorded("COMMAND_ACK", rec["fields"], tuple(rec["src"]))
        (msg,) = ours.receive(frame, rec["t"])
        assert ours.is_ack_for_us(msg)
        (msg,) = theirs.receive(frame, rec["t"])
        assert not theirs.is_ack_for_us(msg)


def test_link_up_follows_heartbeat_age() -> None:
    fake = mavlink.MAVLink(None, 1, 1)
    session = MavlinkSession(heartbeat_timeout_s=3.0)
    assert not session.link_up(0.0)
    session.receive(bytes(fake.heartbeat_encode(12, 3, 81, 19, 3, 3).pack(fake)), 10.0)
    assert session.link_up(12.9)
    assert not session.link_up(13.1)


def test_commands_encode_what_the_contract_accepts() -> None:
    session = MavlinkSession()
    (mode,) = decode(session.set_mode(mode_number("alt_hold")))
    assert (mode.command, mode.param1, mode.param2) == (176, 1.0, 2.0)  # param1=0 is DENIED
    (arm,) = decode(session.arm_disarm(True, force=True, confirmation=2))
    assert (arm.command, arm.param1, arm.param2, arm.confirmation) == (400, 1.0, 21196.0, 2)
    (interval,) = decode(session.set_message_interval(message_id("ATTITUDE"), 50.0))
    assert (interval.command, interval.param1, interval.param2) == (511, 30.0, 20000.0)
    with pytest.raises(ValueError, match="unknown ArduSub mode"):
        mode_number("LOITER")
    with pytest.raises(ValueError, match="unknown MAVLink message"):
        message_id("NOT_A_MESSAGE")


def test_documented_config_section_is_valid_and_matches_the_defaults() -> None:
    import tomllib
    from pathlib import Path

    from rovapp.vehicle import VehicleConfig

    doc = Path(__file__).parents[2] / "docs" / "vehicle-config.toml"
    section = tomllib.loads(doc.read_text())["vehicle"]
    assert VehicleConfig.model_validate(section) == VehicleConfig()


def test_silence_timeout_needs_any_message_not_only_heartbeats() -> None:
    fake = mavlink.MAVLink(None, 1, 1)
    session = MavlinkSession(heartbeat_timeout_s=3.0, silence_timeout_s=0.3)
    session.receive(bytes(fake.heartbeat_encode(12, 3, 81, 19, 3, 3).pack(fake)), 10.0)
    assert session.link_up(10.2) and not session.link_up(10.4)
    attitude = fake.attitude_encode(0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0)
    session.receive(bytes(attitude.pack(fake)), 10.35)
    assert session.link_up(10.6)


def _autopilot_frames() -> tuple[bytes, bytes, bytes]:
    ap = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    return (
        bytes(ap.attitude_encode(1000, 0.1, 0.2, 0.3, 0.0, 0.0, 0.0).pack(ap)),
        bytes(ap.vibration_encode(1000, 0.1, 0.1, 0.1, 0, 0, 0).pack(ap)),
        bytes(ap.heartbeat_encode(12, 3, 209, 19, 4, 3).pack(ap)),
    )


def test_decode_only_the_named_messages_and_count_the_rest() -> None:
    attitude, vibration, heartbeat = _autopilot_frames()
    session = MavlinkSession(decode=["ATTITUDE"])
    # One datagram of three frames, the middle one (VIBRATION) not asked for; and a VIBRATION
    # with a broken CRC: skipped too, since it is never acted on. HEARTBEAT is always decoded.
    broken = bytearray(vibration)
    broken[-1] ^= 0xFF
    got = session.receive(attitude + vibration + heartbeat + bytes(broken), 1.0)
    assert [m.get_type() for m in got] == ["ATTITUDE", "HEARTBEAT"]
    assert (session.skipped, session.received, session.bad_frames) == (2, 2, 0)
    assert session.autopilot is not None
    everything = MavlinkSession()
    got = everything.receive(attitude + vibration + heartbeat + bytes(broken), 1.0)
    assert [m.get_type() for m in got] == ["ATTITUDE", "VIBRATION", "HEARTBEAT"]
    assert (everything.skipped, everything.bad_frames) == (0, 1)
    with pytest.raises(ValueError, match="unknown MAVLink message 'ATITUDE'"):
        MavlinkSession(decode=["ATITUDE"])


def test_decode_filter_survives_enabling_signing() -> None:
    key = bytes(range(32))
    ap = MavlinkSession(source_system=1, source_component=1, target_system=255)
    ap.enable_signing(key, link_id=2, timestamp=1000)
    ours = MavlinkSession(decode=["ATTITUDE"])
    ours.enable_signing(key, link_id=1, timestamp=1000)
    tx = ap._tx  # the autopilot side's signing encoder
    frames = [
        bytes(tx.attitude_encode(1000, 0.1, 0.2, 0.3, 0.0, 0.0, 0.0).pack(tx)),
        bytes(tx.vibration_encode(1000, 0.1, 0.1, 0.1, 0, 0, 0).pack(tx)),
        bytes(tx.heartbeat_encode(12, 3, 209, 19, 4, 3).pack(tx)),
    ]
    assert all(f[2] & 0x01 for f in frames)  # all signed
    got = ours.receive(b"".join(frames), 1.0)
    assert [m.get_type() for m in got] == ["ATTITUDE", "HEARTBEAT"]
    assert ours.skipped == 1 and ours.signing is not None and ours.signing.good == 2
    # An unsigned ATTITUDE is still refused: the filter does not open a way around the check.
    attitude, _, _ = _autopilot_frames()
    assert ours.receive(attitude, 1.1) == [] and ours.bad_frames == 1


def test_what_the_app_reads_is_decoded_even_when_telemetry_is_trimmed() -> None:
    from rovapp.compose import with_telemetry_read
    from rovapp.sensors.compass_mavlink import MavlinkCompass, MavlinkCompassConfig
    from rovapp.sensors.depth_mavlink import MavlinkDepth, MavlinkDepthConfig
    from rovapp.vehicle.config import VehicleConfig
    from tests.sensors.helpers import context

    trimmed = VehicleConfig(telemetry=("VFR_HUD",))
    sensors = [
        MavlinkCompass(MavlinkCompassConfig(), context("compass")),
        MavlinkDepth(MavlinkDepthConfig(message="SCALED_PRESSURE2"), context("depth")),
    ]
    got = with_telemetry_read(trimmed, sensors, supervised=True).telemetry
    # The user's names first, then the drivers' and the supervisor's, each once.
    assert got == ("VFR_HUD", "ATTITUDE", "SCALED_PRESSURE2", "SERVO_OUTPUT_RAW", "SYS_STATUS")
    assert with_telemetry_read(trimmed, [], supervised=False) is trimmed


def test_every_frame_we_send_takes_the_next_sequence_number() -> None:
    # Link monitors count gaps in seq as lost packets (pymavlink's mavutil, MAVProxy, QGC);
    # pymavlink only advances it in MAVLink.send(), which the session does not use.
    s = MavlinkSession()
    frames = [s.heartbeat(), s.rc_override([1500] * 8), s.arm_disarm(True)]
    frames.append(s.param_request_read("X"))
    frames += [s.rc_override([1500] * 8) for _ in range(300)]
    seqs = [decode(f)[0].get_seq() for f in frames]
    assert seqs == [i % 256 for i in range(len(frames))]
