"""The Ping codec byte by byte: frame layout, variable-length messages, the parser's limits.

Frames are checked against the protocol's layout written out by hand (``'B' 'R'``, u16 length,
u16 id, src, dst, payload, u16 byte-sum), so an encoder and a parser that agree on a wrong
layout still fail. The parser's counters (``frames``, ``skipped_bytes``, ``bad_checksums``)
are what a driver reports as corrupt bytes, so they are checked exactly.
"""

from __future__ import annotations

import struct

import pytest
from brping import definitions as d

from rovapp.ping_protocol import (
    MAX_PAYLOAD,
    PING1D_DEFINITIONS,
    PING360_DEFINITIONS,
    PingFrame,
    PingFrameParser,
    decode_payload,
    encode_frame,
    encode_message,
)


def by_hand(message_id: int, payload: bytes, src: int = 0, dst: int = 0) -> bytes:
    body = b"BR" + struct.pack("<HHBB", len(payload), message_id, src, dst) + payload
    return body + struct.pack("<H", sum(body) % 65536)


def test_a_frame_is_the_documented_layout_with_default_ids_zero() -> None:
    assert encode_frame(1211, b"\x01\x02\x03") == by_hand(1211, b"\x01\x02\x03")
    assert encode_frame(1211, b"") == b"BR\x00\x00\xbb\x04\x00\x00" + struct.pack("<H", 0x153)
    assert encode_frame(5, b"x", src=3, dst=9)[6:8] == b"\x03\x09"


def test_ids_and_checksums_above_the_signed_range_are_unsigned_on_the_wire() -> None:
    payload = b"\xff" * 160  # byte sum 40800 + header: a checksum >= 0x8000
    frame = encode_frame(1300, payload, src=200, dst=255)
    assert frame == by_hand(1300, payload, src=200, dst=255)
    assert int.from_bytes(frame[-2:], "little") >= 0x8000
    (parsed,) = PingFrameParser().feed(frame)
    assert (parsed.src_device_id, parsed.dst_device_id, parsed.payload) == (200, 255, payload)


def test_a_too_long_header_is_refused_as_soon_as_its_eight_bytes_are_in() -> None:
    parser = PingFrameParser()
    assert parser.feed(b"BR" + struct.pack("<HHBB", MAX_PAYLOAD + 1, 1300, 0, 0)) == []
    assert parser.skipped_bytes == 8


def test_the_checksum_wraps_at_16_bits() -> None:
    payload = b"\xff" * 300  # byte sum 76500 + header > 65535
    frame = encode_frame(1300, payload)
    assert frame == by_hand(1300, payload)
    (parsed,) = PingFrameParser().feed(frame)
    assert parsed.payload == payload


def test_fixed_messages_pack_by_the_device_table() -> None:
    frame = encode_message(
        PING1D_DEFINITIONS, d.PING1D_DISTANCE_SIMPLE, {"distance": 2500, "confidence": 97}, src=1
    )
    assert frame == by_hand(1211, struct.pack("<IB", 2500, 97), src=1)
    (parsed,) = PingFrameParser().feed(frame)
    assert parsed == PingFrame(1211, 1, 0, struct.pack("<IB", 2500, 97))
    assert decode_payload(PING1D_DEFINITIONS, parsed) == {"distance": 2500, "confidence": 97}


def test_a_variable_message_fills_in_its_length_field() -> None:
    data = bytes(range(7))
    fields = {
        "mode": 1,
        "gain_setting": 2,
        "angle": 100,
        "transmit_duration": 32,
        "sample_period": 222,
        "transmit_frequency": 750,
        "number_of_samples": 7,
        "data_length": 999,  # ignored: the length comes from the data
        "data": data,
    }
    frame = encode_message(PING360_DEFINITIONS, d.PING360_DEVICE_DATA, fields, dst=4)
    payload = struct.pack("<BBHHHHHH", 1, 2, 100, 32, 222, 750, 7, 7) + data
    assert frame == by_hand(2300, payload, dst=4)
    out = decode_payload(PING360_DEFINITIONS, PingFrameParser().feed(frame)[0])
    assert out["data_length"] == 7 and out["data"] == data and out["angle"] == 100


def test_variable_messages_without_a_length_field() -> None:
    # NACK: a fixed u16 then the text; ASCII_TEXT: the text alone (no fixed part at all).
    nack = encode_message(
        PING1D_DEFINITIONS, d.COMMON_NACK, {"nacked_id": 1211, "nack_message": b"no"}
    )
    assert nack == by_hand(2, struct.pack("<H", 1211) + b"no")
    text = encode_message(PING1D_DEFINITIONS, d.COMMON_ASCII_TEXT, {"ascii_message": b"hi"})
    assert text == by_hand(3, b"hi")
    empty = encode_message(PING1D_DEFINITIONS, d.COMMON_ASCII_TEXT, {})
    assert empty == by_hand(3, b"")
    parser = PingFrameParser()
    got = parser.feed(nack + text + empty)
    assert decode_payload(PING1D_DEFINITIONS, got[0]) == {"nacked_id": 1211, "nack_message": b"no"}
    assert decode_payload(PING1D_DEFINITIONS, got[1]) == {"ascii_message": b"hi"}
    assert decode_payload(PING1D_DEFINITIONS, got[2]) == {"ascii_message": b""}


def test_a_profile_of_zero_samples() -> None:
    fields = {
        "distance": 1,
        "confidence": 2,
        "transmit_duration": 3,
        "ping_number": 4,
        "scan_start": 5,
        "scan_length": 6,
        "gain_setting": 7,
    }
    frame = encode_message(PING1D_DEFINITIONS, d.PING1D_PROFILE, fields)
    assert frame == by_hand(1300, struct.pack("<IHHIIIIH", 1, 2, 3, 4, 5, 6, 7, 0))
    out = decode_payload(PING1D_DEFINITIONS, PingFrameParser().feed(frame)[0])
    assert out == {**fields, "profile_data_length": 0, "profile_data": b""}


def test_a_short_payload_is_a_struct_error_and_an_unknown_id_a_key_error() -> None:
    with pytest.raises(struct.error):
        decode_payload(PING1D_DEFINITIONS, PingFrame(1211, 0, 0, b"\x00\x00"))
    with pytest.raises(KeyError):
        decode_payload(PING1D_DEFINITIONS, PingFrame(2300, 0, 0, b""))


def test_a_frame_fed_one_byte_at_a_time_comes_out_once_with_nothing_skipped() -> None:
    frame = by_hand(1211, struct.pack("<IB", 1234, 50), src=1)
    parser = PingFrameParser()
    out = []
    for i in range(len(frame)):
        got = parser.feed(frame[i : i + 1])
        assert got == [] or i == len(frame) - 1
        out += got
    assert [f.payload for f in out] == [struct.pack("<IB", 1234, 50)]
    assert (parser.frames, parser.skipped_bytes, parser.bad_checksums) == (1, 0, 0)


def test_garbage_is_counted_and_a_trailing_b_is_kept_for_the_next_read() -> None:
    frame = by_hand(1211, struct.pack("<IB", 7, 8))
    parser = PingFrameParser()
    assert parser.feed(b"xyzB") == []
    assert parser.skipped_bytes == 3  # the 'B' may start a frame
    assert parser.feed(frame[1:]) == [PingFrame(1211, 0, 0, struct.pack("<IB", 7, 8))]
    assert parser.skipped_bytes == 3
    assert parser.feed(b"noise") == [] and parser.skipped_bytes == 8
    assert parser.feed(b"zzz" + frame) != [] and parser.skipped_bytes == 11
    assert parser.frames == 2 and parser.bad_checksums == 0


def test_a_bad_checksum_drops_one_byte_and_finds_the_frame_behind_it() -> None:
    good = by_hand(1211, struct.pack("<IB", 1, 2))
    bad = bytearray(good)
    bad[-1] ^= 0x01
    parser = PingFrameParser()
    assert parser.feed(bytes(bad) + good) == [PingFrame(1211, 0, 0, struct.pack("<IB", 1, 2))]
    assert parser.bad_checksums == 1 and parser.frames == 1
    assert parser.skipped_bytes == len(bad)  # the 'B', then the rest as noise


def test_the_longest_payload_is_accepted_one_more_byte_is_not() -> None:
    longest = by_hand(2300, bytes(MAX_PAYLOAD))
    parser = PingFrameParser()
    assert [len(f.payload) for f in parser.feed(longest)] == [4096]
    too_long = by_hand(2300, bytes(MAX_PAYLOAD + 1))
    assert parser.feed(too_long) == []
    # Its header is refused at once (nothing waits for 4 kB): the 'B' goes, then the rest.
    assert parser.skipped_bytes == len(too_long) and parser.bad_checksums == 0
    assert parser.frames == 1


def test_a_header_waits_for_all_eight_bytes() -> None:
    frame = by_hand(1211, struct.pack("<IB", 3, 4))
    parser = PingFrameParser()
    assert parser.feed(frame[:7]) == [] and parser.skipped_bytes == 0
    assert parser.feed(frame[7:8]) == [] and parser.skipped_bytes == 0
    assert len(parser.feed(frame[8:])) == 1


def test_the_counters_add_up_over_noise_bad_frames_and_too_long_headers() -> None:
    good = by_hand(1211, struct.pack("<IB", 1, 2))
    bad = bytearray(good)
    bad[-1] ^= 0x01
    too_long = b"BR" + struct.pack("<HHBB", MAX_PAYLOAD + 1, 1300, 0, 0)
    parser = PingFrameParser()
    stream = b"xyz" + bytes(bad) + b"q" + bytes(bad) + too_long + good
    assert parser.feed(stream) == [PingFrame(1211, 0, 0, struct.pack("<IB", 1, 2))]
    assert parser.bad_checksums == 2 and parser.frames == 1
    assert parser.skipped_bytes == 3 + len(bad) + 1 + len(bad) + len(too_long)
