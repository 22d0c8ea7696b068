"""The Ping checksum takes a numpy path for long frames; it must agree with the byte sum."""

from __future__ import annotations

import random

from brping import definitions as d

from rovapp.ping_protocol import (
    _NUMPY_SUM_FROM,
    PING360_DEFINITIONS,
    PingFrameParser,
    _checksum,
    decode_payload,
    encode_message,
)


def test_checksum_agrees_with_the_byte_sum_on_both_sides_of_the_threshold() -> None:
    rng = random.Random(5)
    for size in (0, 1, _NUMPY_SUM_FROM - 1, _NUMPY_SUM_FROM, _NUMPY_SUM_FROM + 1, 1222, 4104):
        data = bytearray(rng.randrange(256) for _ in range(size))
        assert _checksum(data) == sum(data) & 0xFFFF
        assert _checksum(bytes(data)) == sum(data) & 0xFFFF
        for count in (0, size // 2, size):
            assert _checksum(data, count) == sum(data[:count]) & 0xFFFF


def test_long_profiles_parse_and_a_corrupt_one_is_counted_then_skipped() -> None:
    rng = random.Random(9)
    profiles = [bytes(rng.randrange(256) for _ in range(1200)) for _ in range(3)]
    frames = [
        encode_message(
            PING360_DEFINITIONS,
            d.PING360_DEVICE_DATA,
            {
                "mode": 1,
                "gain_setting": 0,
                "angle": k,
                "transmit_duration": 32,
                "sample_period": 222,
                "transmit_frequency": 750,
                "number_of_samples": 1200,
                "data": data,
            },
            src=2,
        )
        for k, data in enumerate(profiles)
    ]
    assert sum(frames[0][:-2]) & 0xFFFF == int.from_bytes(frames[0][-2:], "little")
    bad = bytearray(frames[1])
    bad[500] ^= 0x01
    parser = PingFrameParser()
    # One stream: the parser's buffer is resized after each checksum (no view may linger).
    got = parser.feed(frames[0] + bytes(bad)[:700]) + parser.feed(bytes(bad)[700:] + frames[2])
    assert [decode_payload(PING360_DEFINITIONS, f)["data"] for f in got] == [
        profiles[0],
        profiles[2],
    ]
    assert parser.bad_checksums == 1
