"""What the Ping device cores share: per-client parsing, an output queue with release times."""

from __future__ import annotations

import heapq
import itertools
import struct
from collections.abc import Hashable, Mapping
from typing import Any

from brping import definitions

from rovapp.ping_protocol import (
    PingFrame,
    PingFrameParser,
    decode_payload,
    encode_message,
)

__all__ = ["PingDeviceCore"]

#: Protocol version the simulated firmware speaks (ping-protocol 1.0.0).
PROTOCOL_VERSION = (1, 0, 0)
#: Host device id the replies are addressed to (brping's ``my_id``).
HOST_ID = 0


class PingDeviceCore:
    """Base of the sans-I/O Ping device cores: bytes in (``feed``), bytes out (``drain``).

    Replies are queued with a release time; :meth:`tick` releases those that are due, so a slow
    operation (a Ping360 transmit) answers only after the time the real head would take.
    A separate frame parser is kept per client link so two clients' partial frames never mix.

    Args:
        table: the device's message definitions (common + device table).
        device_id: the id this device puts in ``src_device_id``.
        device_type: ``device_information.device_type`` (1 echosounder, 2 Ping360).
        firmware: (major, minor, patch) reported in ``device_information``.
    """

    def __init__(
        self,
        table: Mapping[int, Mapping[str, Any]],
        *,
        device_id: int,
        device_type: int,
        firmware: tuple[int, int, int],
    ) -> None:
        self._table = table
        self.device_id = device_id
        self._device_type = device_type
        self._firmware = firmware
        self._parsers: dict[Hashable, PingFrameParser] = {}
        self._queue: list[tuple[float, int, bytes]] = []
        self._order = itertools.count()
        self._out: list[bytes] = []
        #: Frames received and handled.
        self.frames_handled = 0
        #: Frames with an id this device does not know (answered with a nack).
        self.unknown_frames = 0

    @property
    def skipped_bytes(self) -> int:
        """Bytes skipped as garbage between frames, over all client links."""
        return sum(p.skipped_bytes for p in self._parsers.values())

    @property
    def bad_checksums(self) -> int:
        """Candidate frames rejected for a wrong checksum, over all client links."""
        return sum(p.bad_checksums for p in self._parsers.values())

    def feed(self, data: bytes, now: float, link: Hashable = None) -> None:
        """Take raw bytes from client ``link`` received at ``now``; replies go to the queue."""
        parser = self._parsers.get(link)
        if parser is None:
            parser = self._parsers[link] = PingFrameParser()
        for frame in parser.feed(data):
            self.frames_handled += 1
            self._handle(frame, now)
        self.tick(now)

    def tick(self, now: float) -> None:
        """Release every queued reply whose time has come and run periodic work."""
        self._periodic(now)
        while self._queue and self._queue[0][0] <= now:
            self._out.append(heapq.heappop(self._queue)[2])

    def forget(self, link: Hashable) -> None:
        """Drop the parser of a client link that is gone (its counts go with it)."""
        self._parsers.pop(link, None)

    def drain(self) -> list[bytes]:
        """Return and forget the bytes released so far, one datagram each."""
        out, self._out = self._out, []
        return out

    def next_release(self) -> float | None:
        """Release time of the earliest queued reply, if any."""
        return self._queue[0][0] if self._queue else None

    # -- helpers for subclasses -------------------------------------------------------------

    def _send(self, message_id: int, fields: Mapping[str, Any], at: float) -> None:
        data = encode_message(self._table, message_id, fields, src=self.device_id, dst=HOST_ID)
        heapq.heappush(self._queue, (at, next(self._order), data))

    def _nack(self, nacked_id: int, text: str, at: float) -> None:
        self._send(
            definitions.COMMON_NACK,
            {"nacked_id": nacked_id, "nack_message": text.encode("ascii")},
            at,
        )

    def _handle(self, frame: PingFrame, now: float) -> None:
        msg_id = frame.message_id
        if msg_id not in self._table:
            self.unknown_frames += 1
            self._nack(msg_id, "unknown message id", now)
            return
        if frame.payload == b"" and self._is_reply_id(msg_id):
            # a "legacy request": an empty message whose id is the wanted reply (brping Ping1D)
            self._request(msg_id, now)
            return
        try:
            fields = decode_payload(self._table, frame)
        except struct.error:  # a payload shorter than its layout
            self._nack(msg_id, "payload too short", now)
            return
        if msg_id == definitions.COMMON_GENERAL_REQUEST:
            self._request(int(fields["requested_id"]), now)
        else:
            self._command(msg_id, fields, now)

    def _request(self, requested_id: int, now: float) -> None:
        if requested_id == definitions.COMMON_PROTOCOL_VERSION:
            major, minor, patch = PROTOCOL_VERSION
            self._send(
                requested_id,
                {
                    "version_major": major,
                    "version_minor": minor,
                    "version_patch": patch,
                    "reserved": 0,
                },
                now,
            )
        elif requested_id == definitions.COMMON_DEVICE_INFORMATION:
            major, minor, patch = self._firmware
            self._send(
                requested_id,
                {
                    "device_type": self._device_type,
                    "device_revision": 1,
                    "firmware_version_major": major,
                    "firmware_version_minor": minor,
                    "firmware_version_patch": patch,
                    "reserved": 0,
                },
                now,
            )
        elif not self._reply(requested_id, now):
            self._nack(requested_id, "cannot provide this message", now)

    def _is_reply_id(self, msg_id: int) -> bool:
        """Whether ``msg_id`` is something the device sends (a "get" message)."""
        return msg_id in (
            definitions.COMMON_PROTOCOL_VERSION,
            definitions.COMMON_DEVICE_INFORMATION,
        )

    def _reply(self, requested_id: int, now: float) -> bool:
        """Queue the device-specific reply to a request; ``False`` if there is none."""
        return False

    def _command(self, msg_id: int, fields: Mapping[str, Any], now: float) -> None:
        """Handle a device-specific set/control message."""
        self._nack(msg_id, "not supported", now)

    def _periodic(self, now: float) -> None:
        """Device-specific periodic work (continuous streaming)."""
