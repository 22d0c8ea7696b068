"""MAVSDK's MavlinkDirect messages <-> MAVLink frames, through pymavlink's codec.

MAVSDK 4's MavlinkDirect plugin hands over every message it receives as a name, a header
(system and component id, the target) and the fields as JSON, and sends messages given the
same way. The MAVSDK backend (:mod:`rovapp.vehicle.mavsdk_backend`) turns those into the
frames the pymavlink backend's :class:`~rovapp.vehicle.session.MavlinkSession` parses, and the
session's frames back into MavlinkDirect messages, so that every rule of the link (heartbeat,
modes, commands and their ACKs, parameters, stream requests, RC override, telemetry) is one
implementation whichever library moves the messages.

Incoming messages are re-framed unsigned with the sender's ids and a per-sender sequence
number (MAVSDK does not pass the original bytes, nor the signature: signing is refused with
this backend at config check). Fields MAVSDK leaves out (extensions it does not know) become
zero, as a MAVLink 2 receiver would read a truncated payload.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

__all__ = ["DirectMessage", "FrameCodecError", "FrameEncoder", "decode_frames"]

_META = ("message_id", "message_name")


class FrameCodecError(ValueError):
    """A MavlinkDirect message pymavlink's dialect cannot represent."""


@dataclass(frozen=True, slots=True)
class DirectMessage:
    """One message as MavlinkDirect carries it (``mavsdk.plugins.mavlink_direct.MavlinkMessage``).

    A plain value so that the conversion is tested without the MAVSDK library.
    """

    message_name: str
    system_id: int
    component_id: int
    target_system_id: int
    target_component_id: int
    fields_json: str


def _classes_by_name() -> dict[str, Any]:
    return {cls.msgname: cls for cls in mavlink.mavlink_map.values()}


_CLASSES = _classes_by_name()


def _field(kind: str, length: int, value: Any) -> Any:
    if kind == "char":
        text = "" if value is None else str(value)
        return text.encode("utf-8", errors="replace")[: length or None]
    if length:  # a numeric array: MAVSDK may send fewer items (trailing zeros), never more
        items = list(value or [])[:length]
        return [*items, *([0] * (length - len(items)))]
    return 0 if value is None else value


class FrameEncoder:
    """Frames for incoming MavlinkDirect messages, one pymavlink encoder per sender.

    Each sender (system, component) keeps its own sequence number, so the session's loss
    counters read MAVSDK's delivery, not a single shared counter.
    """

    def __init__(self) -> None:
        self._senders: dict[tuple[int, int], Any] = {}

    def frame(self, message: DirectMessage) -> bytes:
        """The MAVLink 2 frame of ``message``.

        Raises:
            FrameCodecError: an unknown message name or fields that do not fit its definition.
        """
        cls = _CLASSES.get(message.message_name)
        if cls is None:
            raise FrameCodecError(f"{message.message_name}: not in pymavlink's ardupilotmega")
        try:
            fields = json.loads(message.fields_json) if message.fields_json else {}
        except json.JSONDecodeError as exc:
            raise FrameCodecError(f"{message.message_name}: fields are not JSON: {exc}") from exc
        if not isinstance(fields, dict):
            raise FrameCodecError(f"{message.message_name}: fields are not a JSON object")
        # array_lengths follows the wire order (ordered_fieldnames), fieldtypes the declared one
        lengths = dict(zip(cls.ordered_fieldnames, cls.array_lengths, strict=True))
        try:
            args = [
                _field(kind, lengths[name], fields.get(name))
                for name, kind in zip(cls.fieldnames, cls.fieldtypes, strict=True)
            ]
        except (TypeError, ValueError) as exc:  # a scalar where an array belongs, and the like
            raise FrameCodecError(f"{message.message_name}: {exc}") from exc
        key = (message.system_id, message.component_id)
        sender = self._senders.get(key)
        if sender is None:
            sender = mavlink.MAVLink(None, srcSystem=key[0], srcComponent=key[1])
            self._senders[key] = sender
        try:
            frame = bytes(cls(*args).pack(sender))
        except Exception as exc:  # struct.error, TypeError, ValueError: the fields do not fit
            raise FrameCodecError(f"{message.message_name}: {exc}") from exc
        sender.seq = (sender.seq + 1) % 256
        return frame


def decode_frames(parser: Any, data: bytes) -> list[DirectMessage]:
    """The MavlinkDirect messages of the frames in ``data`` (parsed by pymavlink ``parser``).

    Undecodable bytes are dropped: ``data`` comes from our own session, so they would be a bug.
    """
    out = []
    for msg in parser.parse_buffer(data) or []:
        kind = msg.get_type()
        if kind in ("BAD_DATA", "SKIPPED"):
            continue
        fields = {k: v for k, v in msg.to_dict().items() if k != "mavpackettype"}
        out.append(
            DirectMessage(
                kind,
                msg.get_srcSystem(),
                msg.get_srcComponent(),
                int(fields.get("target_system", 0)),
                int(fields.get("target_component", 0)),
                json.dumps(fields, separators=(",", ":")),
            )
        )
    return out
