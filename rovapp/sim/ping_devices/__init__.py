"""Sans-I/O cores of the simulated Blue Robotics Ping1D and Ping360 (bytes in, bytes out)."""

from __future__ import annotations

from rovapp.ping_protocol import (
    PING1D_DEFINITIONS,
    PING360_DEFINITIONS,
    PingFrame,
    PingFrameParser,
    decode_payload,
    encode_frame,
    encode_message,
)
from rovapp.sim.ping_devices.base import PingDeviceCore
from rovapp.sim.ping_devices.ping1d import Ping1DDevice, Ping1DSource
from rovapp.sim.ping_devices.ping360 import Ping360Device, Ping360Source

__all__ = [
    "PING1D_DEFINITIONS",
    "PING360_DEFINITIONS",
    "Ping1DDevice",
    "Ping1DSource",
    "Ping360Device",
    "Ping360Source",
    "PingDeviceCore",
    "PingFrame",
    "PingFrameParser",
    "decode_payload",
    "encode_frame",
    "encode_message",
]
