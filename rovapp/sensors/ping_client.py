"""Request/reply over the Ping protocol on any :class:`~rovapp.sensors.links.ByteLink`.

Framing and payload layouts are the shared sans-I/O codec (``rovapp.ping_protocol``,
which works around brping 0.2.5's id-1211 clash); this module adds the asynchronous half: a reader
task that parses whatever bytes arrive and resolves the future of the request waiting for that
message id. Nothing here sleeps or polls: a request awaits its reply future against a deadline on
the injected clock.
"""

from __future__ import annotations

import asyncio
import struct
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from brping import definitions as d

from rovapp.clock import Clock
from rovapp.ping_protocol import (
    PingFrame,
    PingFrameParser,
    decode_payload,
    encode_message,
)
from rovapp.sensors.health import HealthTracker
from rovapp.sensors.links import ByteLink, LinkClosedError
from rovapp.sensors.timing import wait_with_timeout

__all__ = ["PingClient", "PingNackError", "PreparedCommand"]

Fields = dict[str, Any]
#: Pending replies are keyed (message id, acked id): data replies use acked id 0.
_Key = tuple[int, int]


class PingNackError(Exception):
    """The device refused a message (``nack``)."""


@dataclass(frozen=True, slots=True)
class PreparedCommand:
    """A command framed once and sent many times (:meth:`PingClient.prepare`).

    Attributes:
        frame: the encoded frame, addressed to the client's device.
        key: the (message id, acked id) of the reply it waits for.
    """

    frame: bytes
    key: _Key


class PingClient:
    """One Ping device on one link.

    Args:
        link: the open link.
        table: the device's message definitions (common + device table).
        clock: deadlines are on this clock.
        health: counts bad checksums and malformed frames.
        device_id: ``dst_device_id`` of what we send (0 reaches any device).
    """

    def __init__(
        self,
        link: ByteLink,
        table: Mapping[int, Mapping[str, Any]],
        clock: Clock,
        health: HealthTracker,
        *,
        device_id: int = 0,
    ) -> None:
        self._link = link
        self._table = table
        self._clock = clock
        self._health = health
        self._dst = device_id
        self._parser = PingFrameParser()
        self._pending: dict[_Key, asyncio.Future[Fields]] = {}
        self._error: LinkClosedError | None = None
        #: Frames with a payload too short for their layout, or an id the device table lacks.
        self.malformed = 0
        #: Valid frames nobody waited for (late replies after a timeout, streams).
        self.unsolicited = 0
        #: Bytes skipped by the parser over the life of this client (resyncs included).
        self.skipped_bytes = 0

    async def read_loop(self) -> None:
        """Feed received bytes to the parser until the link fails; never raises on bad bytes."""
        try:
            while True:
                chunk = await self._link.receive()
                self.feed(chunk)
        except LinkClosedError as exc:
            self._fail(exc)
        except Exception as exc:
            # a bug below us must not leave the requester waiting out timeouts in silence: end
            # the session with the cause in the health record, and keep the traceback attached
            error = LinkClosedError(f"reader failed: {exc!r}")
            error.__cause__ = exc
            self._fail(error)
            raise

    def _fail(self, exc: LinkClosedError) -> None:
        self._error = exc
        for fut in self._pending.values():
            if not fut.done():
                fut.set_exception(exc)
        self._pending.clear()

    def feed(self, chunk: bytes) -> list[PingFrame]:
        """Parse ``chunk`` and dispatch every complete frame (exposed for benchmarks)."""
        parser = self._parser
        bad, skipped = parser.bad_checksums, parser.skipped_bytes
        frames = parser.feed(chunk)
        self._health.bad_checksums += parser.bad_checksums - bad
        self.skipped_bytes += parser.skipped_bytes - skipped
        for frame in frames:
            self._dispatch(frame)
        return frames

    def resync(self) -> None:
        """Drop any partial frame buffered so far.

        Called after a timeout: a garbage ``BR`` header claiming a long payload would otherwise
        hold back every later reply until that many bytes arrived.
        """
        self._parser = PingFrameParser()

    def _dispatch(self, frame: PingFrame) -> None:
        msg_id = frame.message_id
        if msg_id not in self._table:
            self.malformed += 1
            return
        try:
            fields = decode_payload(self._table, frame)
        except (struct.error, ValueError):
            self.malformed += 1
            return
        if msg_id == d.COMMON_NACK:
            nacked = int(fields["nacked_id"])
            text = bytes(fields.get("nack_message", b"")).decode("ascii", "replace")
            for key in ((nacked, 0), (d.COMMON_ACK, nacked)):
                fut = self._pending.pop(key, None)
                if fut is not None and not fut.done():
                    fut.set_exception(PingNackError(f"message {nacked} refused: {text}"))
                    return
            self.unsolicited += 1
            return
        key = (msg_id, int(fields["acked_id"]) if msg_id == d.COMMON_ACK else 0)
        fut = self._pending.pop(key, None)
        if fut is None or fut.done():
            self.unsolicited += 1
            return
        fut.set_result(fields)

    async def _exchange(self, frame: bytes, key: _Key, within_s: float) -> Fields:
        if self._error is not None:
            raise self._error
        fut: asyncio.Future[Fields] = asyncio.get_running_loop().create_future()
        old = self._pending.pop(key, None)
        if old is not None and not old.done():
            old.cancel()
        self._pending[key] = fut
        try:
            await self._link.send(frame)
            return await wait_with_timeout(self._clock, fut, within_s)
        finally:
            if self._pending.get(key) is fut:
                del self._pending[key]

    async def request(self, message_id: int, within_s: float) -> Fields:
        """Ask for message ``message_id`` (``general_request``) and return its fields.

        Raises:
            TimeoutError: no reply within ``within_s`` clock seconds.
            PingNackError: the device refused.
            LinkClosedError: the link failed.
        """
        frame = encode_message(
            self._table, d.COMMON_GENERAL_REQUEST, {"requested_id": message_id}, dst=self._dst
        )
        return await self._exchange(frame, (message_id, 0), within_s)

    async def command(
        self,
        message_id: int,
        fields: Mapping[str, Any],
        within_s: float,
        *,
        reply_id: int = d.COMMON_ACK,
    ) -> Fields:
        """Send a set/control message and wait for its ``ack`` (or for ``reply_id``).

        Raises:
            TimeoutError: no reply within ``within_s`` clock seconds.
            PingNackError: the device refused.
            LinkClosedError: the link failed.
        """
        prepared = self.prepare(message_id, fields, reply_id=reply_id)
        return await self._exchange(prepared.frame, prepared.key, within_s)

    def prepare(
        self, message_id: int, fields: Mapping[str, Any], *, reply_id: int = d.COMMON_ACK
    ) -> PreparedCommand:
        """Frame a command once, for a driver that repeats it (the Ping360's sector angles).

        Raises:
            KeyError: the id is not in the table or a field is missing.
        """
        frame = encode_message(self._table, message_id, fields, dst=self._dst)
        key = (d.COMMON_ACK, message_id) if reply_id == d.COMMON_ACK else (reply_id, 0)
        return PreparedCommand(frame, key)

    async def send_prepared(self, prepared: PreparedCommand, within_s: float) -> Fields:
        """Send a :meth:`prepare`-d command and wait for its reply, as :meth:`command` does.

        Raises:
            TimeoutError: no reply within ``within_s`` clock seconds.
            PingNackError: the device refused.
            LinkClosedError: the link failed.
        """
        return await self._exchange(prepared.frame, prepared.key, within_s)
