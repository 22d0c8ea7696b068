"""Unsigned MAVLink 2 frames, byte for byte as pymavlink packs them, with less work per frame.

The emulator sends ~100 telemetry frames a simulated second; pymavlink's ``MAVLink_message._pack``
builds a header object, a bytearray, a CRC object and four small structs for each (~2.5 % of
the lockstep demo). :func:`pack_unsigned` keeps pymavlink's generated payload code (field
order, arrays, extensions) and does the framing itself: trailing zeros stripped as MAVLink 2
does, the same header fields, the same CRC-16/MCRF4XX with the message's CRC extra.
Signed frames stay with pymavlink (the emulator checks ``mav.signing.sign_outgoing``).
"""

from __future__ import annotations

import struct
from typing import Any, Final

from pymavlink.dialects.v20 import ardupilotmega as mavlink

__all__ = ["FAST_FRAMING", "pack_unsigned"]

_HEADER: Final = struct.Struct("<BBBBBBBHB")
_CRC: Final = struct.Struct("<H")
_MCRF4XX: Final[Any] = getattr(mavlink, "mcrf4xx", None)
#: Whether the fast path is available (pymavlink found ``fastcrc``, as its own fast CRC needs).
FAST_FRAMING: Final = _MCRF4XX is not None


def _payload_only(mav: Any, crc_extra: int, payload: bytes, force_mavlink1: bool = False) -> bytes:
    # Stands in for MAVLink_message._pack on one message: its generated pack() hands us the
    # payload it serialised and we frame it.
    return payload


def pack_unsigned(mav: Any, msg: Any) -> bytes:
    """The MAVLink 2 frame ``msg.pack(mav)`` gives when ``mav`` does not sign.

    Raises:
        RuntimeError: without ``fastcrc`` (check :data:`FAST_FRAMING` first).
    """
    if _MCRF4XX is None:
        raise RuntimeError("pack_unsigned needs fastcrc (see FAST_FRAMING)")
    msg._pack = _payload_only
    try:
        payload: bytes = msg.pack(mav)
    finally:
        del msg._pack  # the message's own _pack again, should anyone pack it later
    # MAVLink 2 truncates trailing zero bytes, keeping at least one
    body = payload.rstrip(b"\x00") or payload[:1]
    msg_id = msg.get_msgId()  # not msg.id: BATTERY_STATUS has a field of that name
    head = _HEADER.pack(
        253,
        len(body),
        0,
        0,
        mav.seq,
        mav.srcSystem,
        mav.srcComponent,
        msg_id & 0xFFFF,
        msg_id >> 16,
    )
    frame = head + body
    crc = _MCRF4XX(frame[1:], 0xFFFF)
    crc = _MCRF4XX(bytes((msg.crc_extra,)), crc)
    return frame + _CRC.pack(crc)
