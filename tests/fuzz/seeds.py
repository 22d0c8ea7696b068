"""Valid inputs the fuzzers mutate: a recording, a model file, MAVLink and Ping frames."""

from __future__ import annotations

import io
import json
from functools import cache
from pathlib import Path

from mcap.writer import Writer
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from rovapp.ping_protocol import PING1D_DEFINITIONS, encode_message

ROOT = Path(__file__).resolve().parents[2]


@cache
def model_file() -> bytes:
    """The shipped contour model."""
    return (ROOT / "rovapp" / "data" / "contour-fit2felm.json").read_bytes()


@cache
def recording() -> bytes:
    """A tiny MCAP recording: two sensor readings in rovapp's JSON encoding."""
    out = io.BytesIO()
    writer = Writer(out)
    writer.start()
    schema = writer.register_schema("RangeReading", "jsonschema", b"{}")
    channel = writer.register_channel("sensors.ping1d", "json", schema)
    for i in range(2):
        data = {"stamp": float(i), "distance_m": 0.65, "confidence": 1.0, "source": "ping1d"}
        writer.add_message(channel, i * 10**9, json.dumps(data).encode(), i * 10**9)
    writer.finish()  # type: ignore[no-untyped-call]
    return out.getvalue()


@cache
def mavlink_frames() -> bytes:
    """An autopilot HEARTBEAT, ATTITUDE, STATUSTEXT and COMMAND_ACK."""
    mav = mavlink.MAVLink(None, 1, 1)
    msgs = [
        mav.heartbeat_encode(12, 3, 209, 2, 4, 3),
        mav.attitude_encode(1, 0.1, 0.2, 0.3, 0.0, 0.0, 0.0),
        mav.statustext_encode(6, b"Arming motors"),
        mav.command_ack_encode(400, 0, 0, 0, 255, 191),
    ]
    return b"".join(bytes(m.pack(mav)) for m in msgs)


@cache
def ping_frames() -> bytes:
    """A Ping1D distance reply and a general-info reply."""
    return encode_message(
        PING1D_DEFINITIONS, 1211, {"distance": 650, "confidence": 90}, src=1
    ) + encode_message(
        PING1D_DEFINITIONS,
        1212,
        {
            "distance": 650,
            "confidence": 90,
            "transmit_duration": 100,
            "ping_number": 1,
            "scan_start": 0,
            "scan_length": 10000,
            "gain_setting": 0,
        },
        src=1,
    )
