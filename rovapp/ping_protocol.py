"""Sans-I/O codec of the Blue Robotics Ping protocol, shared by the drivers and the simulator.

Frame: ``'B' 'R'``, payload length (u16 LE), message id (u16 LE), source and destination device
ids (u8 each), payload, checksum (u16 LE, the byte sum of everything before it).

Payload layouts come from brping's generated ``brping.definitions`` - but per device, as
``payload_dict_common`` plus that device's own table. brping 0.2.5 itself merges every device's
table into ``payload_dict_all``, where the S500's ``altitude`` (``altitude_mm``, ``quality``)
overwrites the Ping1D's ``distance_simple`` (1211), so ``brping.PingMessage``/``PingParser`` built
with their defaults decode our 1211 under the wrong field names (rov-domain.md §3.4). Framing is
also ours: brping's parser prints to stdout on unknown ids and does not count what it skips.
"""

from __future__ import annotations

import struct
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Final

import numpy as np
from brping import definitions

__all__ = [
    "PING1D_DEFINITIONS",
    "PING360_DEFINITIONS",
    "PingFrame",
    "PingFrameParser",
    "decode_payload",
    "encode_frame",
    "encode_message",
]

HEADER_LENGTH: Final = 8
CHECKSUM_LENGTH: Final = 2
#: Longest payload we accept; a Ping360 profile of 1200 samples is 1214 bytes.
MAX_PAYLOAD: Final = 4096

#: Message tables of each device, without the cross-device id clashes of ``payload_dict_all``.
PING1D_DEFINITIONS: Final[Mapping[int, Mapping[str, Any]]] = {
    **definitions.payload_dict_common,
    **definitions.payload_dict_ping1d,
}
PING360_DEFINITIONS: Final[Mapping[int, Mapping[str, Any]]] = {
    **definitions.payload_dict_common,
    **definitions.payload_dict_ping360,
}
# Messages whose last field is a byte array after the fixed part (its length field included).
_VARIABLE: Final = frozenset(
    {
        definitions.COMMON_NACK,
        definitions.COMMON_ASCII_TEXT,
        definitions.PING1D_PROFILE,
        definitions.PING360_DEVICE_DATA,
        definitions.PING360_AUTO_DEVICE_DATA,
    }
)


@dataclass(frozen=True, slots=True)
class PingFrame:
    """One checksum-verified frame.

    Attributes:
        message_id: the Ping message id.
        src_device_id: sender's device id.
        dst_device_id: addressee's device id.
        payload: the raw payload bytes.
    """

    message_id: int
    src_device_id: int
    dst_device_id: int
    payload: bytes


#: From this many bytes on, numpy's byte sum beats the builtin ``sum`` (~1.2 µs call cost
#: against ~4 ns a byte): a 1200-sample Ping360 profile sums in ~1.6 µs instead of ~5 µs.
_NUMPY_SUM_FROM = 256


def _checksum(data: bytes | bytearray, count: int = -1) -> int:
    """Byte sum (mod 2^16) of the first ``count`` bytes of ``data`` (-1: all of it)."""
    n = len(data) if count < 0 else count
    if n < _NUMPY_SUM_FROM:
        return sum(data if n == len(data) else data[:n]) & 0xFFFF
    # The view is dropped before this returns, so a bytearray stays resizable.
    return int(np.frombuffer(data, np.uint8, n).sum()) & 0xFFFF


def encode_frame(message_id: int, payload: bytes, *, src: int = 0, dst: int = 0) -> bytes:
    """Frame ``payload`` as message ``message_id`` from device ``src`` to ``dst``."""
    head = struct.pack("<2sHHBB", b"BR", len(payload), message_id, src, dst)
    body = head + payload
    return body + struct.pack("<H", _checksum(body))


def encode_message(
    table: Mapping[int, Mapping[str, Any]],
    message_id: int,
    fields: Mapping[str, Any],
    *,
    src: int = 0,
    dst: int = 0,
) -> bytes:
    """Pack ``fields`` by the layout in ``table`` and frame the result.

    For variable-length messages the trailing byte field is appended and its length field (the
    field before it) is filled in, so callers pass only the data.

    Raises:
        KeyError: the id is not in ``table`` or a field is missing.
    """
    spec = table[message_id]
    names: tuple[str, ...] = spec["field_names"]
    fmt = "<" + spec["format"]
    if message_id in _VARIABLE:
        data = bytes(fields.get(names[-1], b""))
        fixed_names = names[:-1]
        has_length = bool(fixed_names) and fixed_names[-1].endswith("length")
        values = [
            len(data) if has_length and i == len(fixed_names) - 1 else fields[name]
            for i, name in enumerate(fixed_names)
        ]
        payload = (struct.pack(fmt, *values) if values else b"") + data
    else:
        payload = struct.pack(fmt, *[fields[name] for name in names])
    return encode_frame(message_id, payload, src=src, dst=dst)


def decode_payload(table: Mapping[int, Mapping[str, Any]], frame: PingFrame) -> dict[str, Any]:
    """Unpack a frame's payload into named fields by the layout in ``table``.

    Raises:
        KeyError: the id is not in ``table``.
        struct.error: the payload is shorter than the message's fixed part.
    """
    spec = table[frame.message_id]
    names: tuple[str, ...] = spec["field_names"]
    fmt = "<" + spec["format"]
    size = struct.calcsize(fmt)
    if frame.message_id in _VARIABLE:
        values = struct.unpack(fmt, frame.payload[:size]) if size else ()
        out = dict(zip(names[:-1], values, strict=True))
        out[names[-1]] = frame.payload[size:]
        return out
    return dict(zip(names, struct.unpack(fmt, frame.payload[:size]), strict=True))


class PingFrameParser:
    """Byte stream in, frames out; garbage between frames is skipped and counted.

    A bad checksum drops only the leading ``'B'`` and rescans, so a frame hidden right after
    noise is still found.
    """

    __slots__ = ("_buf", "bad_checksums", "frames", "skipped_bytes")

    def __init__(self) -> None:
        self._buf = bytearray()
        #: Bytes discarded because they were not part of a valid frame.
        self.skipped_bytes = 0
        #: Candidate frames rejected for a wrong checksum.
        self.bad_checksums = 0
        #: Frames returned so far.
        self.frames = 0

    def feed(self, data: bytes) -> list[PingFrame]:
        """Append ``data`` and return every complete frame it finishes."""
        buf = self._buf
        buf += data
        out: list[PingFrame] = []
        while True:
            start = buf.find(b"BR")
            if start < 0:
                # keep a trailing 'B' that may start the next frame
                keep = 1 if buf.endswith(b"B") else 0
                self.skipped_bytes += len(buf) - keep
                del buf[: len(buf) - keep]
                break
            if start:
                self.skipped_bytes += start
                del buf[:start]
            if len(buf) < HEADER_LENGTH:
                break
            length, msg_id, src, dst = struct.unpack_from("<HHBB", buf, 2)
            if length > MAX_PAYLOAD:
                self.skipped_bytes += 1
                del buf[:1]
                continue
            total = HEADER_LENGTH + length + CHECKSUM_LENGTH
            if len(buf) < total:
                break
            (checksum,) = struct.unpack_from("<H", buf, total - CHECKSUM_LENGTH)
            if checksum != _checksum(buf, total - CHECKSUM_LENGTH):
                self.bad_checksums += 1
                self.skipped_bytes += 1
                del buf[:1]
                continue
            out.append(
                PingFrame(msg_id, src, dst, bytes(buf[HEADER_LENGTH : HEADER_LENGTH + length]))
            )
            self.frames += 1
            del buf[:total]
        return out
