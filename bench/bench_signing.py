"""MAVLink 2 signing costs: pack and parse of one RC override frame, unsigned vs signed.

Run: .venv/bin/python bench/bench_signing.py [--frames N]
"""

from __future__ import annotations

import argparse
import timeit

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from rovapp.safety.signing import SigningCounters, VerifyingMAVLink, make_signing
from rovapp.vehicle.session import MavlinkSession

KEY = bytes(range(32))
CHANNELS = [1500, 1500, 1600, 1450, 1550, 1500, 65535, 65535]


def main() -> None:
    """Print per-frame costs (best of 5 runs) and the frame sizes."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--frames", type=int, default=20_000)
    n = parser.parse_args().frames
    plain = MavlinkSession()
    signed = MavlinkSession()
    signed.enable_signing(KEY, link_id=0, timestamp=10**10)
    pack_plain = min(timeit.repeat(lambda: plain.rc_override(CHANNELS), number=n, repeat=5)) / n
    pack_signed = min(timeit.repeat(lambda: signed.rc_override(CHANNELS), number=n, repeat=5)) / n
    frames = [signed.rc_override(CHANNELS) for _ in range(n)]

    def unchecked() -> None:
        rx = mavlink.MAVLink(None, 1, 1)
        for frame in frames:
            rx.parse_buffer(frame)

    def verified() -> None:
        state = make_signing(KEY, link_id=0, timestamp=0, sign_outgoing=False)
        rx = VerifyingMAVLink(1, 1, signing=state, counters=SigningCounters())
        for frame in frames:
            rx.parse_buffer(frame)
        assert rx.counters.good == n

    parse_plain = min(timeit.repeat(unchecked, number=1, repeat=5)) / n
    parse_signed = min(timeit.repeat(verified, number=1, repeat=5)) / n
    us = 1e6
    print(
        f"pack RC override:  unsigned {pack_plain * us:5.1f} us, signed {pack_signed * us:5.1f} us"
    )
    print(
        f"parse signed: unchecked {parse_plain * us:5.1f} us, verified {parse_signed * us:5.1f} us"
    )
    sizes = len(plain.rc_override(CHANNELS)), len(frames[0])
    print(f"frame size:        unsigned {sizes[0]} B, signed {sizes[1]} B")


if __name__ == "__main__":
    main()
