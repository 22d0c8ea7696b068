"""Ping protocol framing, checksums, garbage handling and the per-device payload tables."""

from __future__ import annotations

import struct

from brping import definitions as d
from brping import pingmessage
from hypothesis import given
from hypothesis import strategies as st

from rovapp.sim.ping_devices import (
    PING1D_DEFINITIONS,
    PingFrame,
    PingFrameParser,
    decode_payload,
    encode_frame,
    encode_message,
)

# ping-protocol docs: general_request for protocol_version
DOC_VECTOR = bytes.fromhex("42520200060000000500a100")


def test_documented_vector_round_trips() -> None:
    assert encode_message(PING1D_DEFINITIONS, d.COMMON_GENERAL_REQUEST, {"requested_id": 5}) == (
        DOC_VECTOR
    )
    frames = PingFrameParser().feed(DOC_VECTOR)
    assert frames == [PingFrame(6, 0, 0, b"\x05\x00")]


def test_garbage_between_frames_is_skipped_and_counted() -> None:
    parser = PingFrameParser()
    corrupt = bytearray(DOC_VECTOR)
    corrupt[-1] ^= 0xFF
    stream = b"xxBB" + DOC_VECTOR + b"R\x00garbage" + bytes(corrupt) + DOC_VECTOR
    frames = parser.feed(stream)
    assert len(frames) == 2
    assert parser.bad_checksums == 1
    assert parser.skipped_bytes == len(stream) - 2 * len(DOC_VECTOR)


@given(st.binary(max_size=40), st.integers(min_value=1, max_value=11))
def test_frames_survive_noise_and_any_split(noise: bytes, cut: int) -> None:
    parser = PingFrameParser()
    stream = noise.replace(b"B", b"b") + DOC_VECTOR + DOC_VECTOR
    split = len(noise) + cut
    frames = parser.feed(stream[:split]) + parser.feed(stream[split:])
    assert [f.message_id for f in frames] == [6, 6]


def test_distance_simple_uses_the_ping1d_layout_not_the_s500_clash() -> None:
    frame_bytes = encode_message(
        PING1D_DEFINITIONS, d.PING1D_DISTANCE_SIMPLE, {"distance": 1234, "confidence": 87}, src=1
    )
    (frame,) = PingFrameParser().feed(frame_bytes)
    assert decode_payload(PING1D_DEFINITIONS, frame) == {"distance": 1234, "confidence": 87}
    assert frame.payload == struct.pack("<IB", 1234, 87)
    # brping 0.2.5's default table decodes the same bytes as the S500's `altitude`
    msg = pingmessage.PingMessage(msg_data=bytearray(frame_bytes))
    assert msg.name == "altitude"
    assert not hasattr(msg, "distance")


def test_variable_length_payload_fills_its_length_field() -> None:
    data = bytes(range(200))
    fields = {
        "distance": 1,
        "confidence": 2,
        "transmit_duration": 3,
        "ping_number": 4,
        "scan_start": 5,
        "scan_length": 6,
        "gain_setting": 7,
        "profile_data": data,
    }
    raw = encode_message(PING1D_DEFINITIONS, d.PING1D_PROFILE, fields)
    (frame,) = PingFrameParser().feed(raw)
    out = decode_payload(PING1D_DEFINITIONS, frame)
    assert out["profile_data_length"] == 200
    assert out["profile_data"] == data
    # and brping's own parser agrees on the framing and checksum
    parser = pingmessage.PingParser()
    states = [parser.parse_byte(b) for b in raw]
    assert states[-1] == pingmessage.PingParser.NEW_MESSAGE


def test_encode_frame_checksum() -> None:
    raw = encode_frame(1211, b"\x01\x02", src=3, dst=4)
    assert struct.unpack("<H", raw[-2:])[0] == sum(raw[:-2]) & 0xFFFF
