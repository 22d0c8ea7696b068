"""ArduPilot's SITL JSON physics protocol, as bytes: servo frames in, state lines out.

The firmware (``--model JSON:HOST``) sends one binary servo frame per physics step to UDP
``9002 + 10·instance`` and blocks until the backend answers with one JSON state line
(ArduPilot ``libraries/SITL/examples/JSON/readme.md``, ``SIM_JSON.cpp``)::

    uint16 magic = 18458 (16 channels) or 29569 (32 channels, SERVO_32_ENABLE)
    uint16 frame_rate      the step the firmware asks for, Hz (SIM_RATE_HZ)
    uint32 frame_count     +1 per frame; back to 0 when the firmware restarts; repeated when
                           the firmware re-sends a frame it got no answer to
    uint16 pwm[16 | 32]    servo outputs, µs (0 on a channel nothing drives)

The answer is a newline, the JSON and a newline: the firmware's parser is a
``strstr``/``sscanf`` scan, so the JSON is written without spaces, vectors as ``[x,y,z]``.
Nothing here does I/O.
"""

from __future__ import annotations

import json
import struct
from dataclasses import dataclass
from enum import Enum
from typing import Final

__all__ = [
    "MAGIC_16",
    "MAGIC_32",
    "FrameKind",
    "FrameTracker",
    "ServoFrame",
    "ServoFrameError",
    "encode_state",
    "parse_servo_frame",
]

#: Magic of a 16-channel servo frame (40 bytes).
MAGIC_16: Final = 18458
#: Magic of a 32-channel servo frame (72 bytes, ``SERVO_32_ENABLE = 1``).
MAGIC_32: Final = 29569
_HEADER = struct.Struct("<HHI")
_CHANNELS = {MAGIC_16: 16, MAGIC_32: 32}


class ServoFrameError(ValueError):
    """A datagram that is not a servo frame (wrong length, magic or frame rate)."""


@dataclass(frozen=True, slots=True)
class ServoFrame:
    """One decoded servo frame.

    Attributes:
        frame_rate: the physics rate the firmware asks for, Hz (> 0).
        frame_count: the firmware's frame counter.
        pwm: the servo outputs, µs, 16 or 32 of them (0: not driven).
    """

    frame_rate: int
    frame_count: int
    pwm: tuple[int, ...]


def parse_servo_frame(data: bytes) -> ServoFrame:
    """Decode one servo frame.

    Raises:
        ServoFrameError: the length does not match the magic, the magic is unknown, or the
            frame rate is 0.
    """
    if len(data) < _HEADER.size:
        raise ServoFrameError(f"servo frame of {len(data)} bytes: shorter than its header")
    magic, rate, count = _HEADER.unpack_from(data)
    channels = _CHANNELS.get(magic)
    if channels is None:
        raise ServoFrameError(f"servo frame magic {magic}: expected {MAGIC_16} or {MAGIC_32}")
    expected = _HEADER.size + 2 * channels
    if len(data) != expected:
        raise ServoFrameError(
            f"servo frame of {len(data)} bytes: magic {magic} means {expected} bytes"
        )
    if rate == 0:
        raise ServoFrameError("servo frame with frame_rate 0")
    pwm = struct.unpack_from(f"<{channels}H", data, _HEADER.size)
    return ServoFrame(rate, count, pwm)


class FrameKind(Enum):
    """How a frame relates to the one before it (see :class:`FrameTracker`)."""

    #: The first frame, or the next one (count + 1): step the physics.
    NEXT = "next"
    #: A skipped count (datagrams lost): step the physics, count the gap.
    GAP = "gap"
    #: The same count again: the firmware got no answer in time; answer again, do not step.
    REPEAT = "repeat"
    #: A count lower than the last: the firmware restarted; reset the vehicle and time.
    RESTART = "restart"


class FrameTracker:
    """Classifies each frame by its ``frame_count`` and counts what it saw.

    Attributes:
        frames: frames classified.
        gaps: frames missing between two counts (sum over every gap).
        repeats: repeated frames.
        restarts: firmware restarts seen (a count that went back).
    """

    __slots__ = ("_last", "frames", "gaps", "repeats", "restarts")

    def __init__(self) -> None:
        self._last: int | None = None
        self.frames = 0
        self.gaps = 0
        self.repeats = 0
        self.restarts = 0

    def classify(self, frame_count: int) -> FrameKind:
        """The kind of the frame with ``frame_count``; updates the counters."""
        last, self._last = self._last, frame_count
        self.frames += 1
        if last is None or frame_count == last + 1:
            return FrameKind.NEXT
        if frame_count == last:
            self.repeats += 1
            return FrameKind.REPEAT
        if frame_count < last:
            self.restarts += 1
            return FrameKind.RESTART
        self.gaps += frame_count - last - 1
        return FrameKind.GAP


def _vector(values: tuple[float, float, float]) -> list[float]:
    return [round(v, 9) for v in values]


def encode_state(
    timestamp: float,
    gyro: tuple[float, float, float],
    accel_body: tuple[float, float, float],
    position_ned: tuple[float, float, float],
    velocity_ned: tuple[float, float, float],
    attitude: tuple[float, float, float],
) -> bytes:
    """One state line for the firmware: newline, JSON without spaces, newline.

    Args:
        timestamp: physics time since the firmware's (re)start, s.
        gyro: body rates (roll, pitch, yaw), rad/s.
        accel_body: specific force in the body frame, m/s² ((0, 0, −g) level at rest).
        position_ned: position from the origin (north, east, down), m.
        velocity_ned: velocity (north, east, down), m/s.
        attitude: roll, pitch, yaw, rad.
    """
    state = {
        "timestamp": round(timestamp, 9),
        "imu": {"gyro": _vector(gyro), "accel_body": _vector(accel_body)},
        "position": _vector(position_ned),
        "velocity": _vector(velocity_ned),
        "attitude": _vector(attitude),
    }
    return b"\n" + json.dumps(state, separators=(",", ":")).encode("ascii") + b"\n"
