"""The MAVSDK backend (``backend = "mavsdk"``): the vehicle link with MAVSDK moving the messages.

What the link needs, and what MAVSDK 4.1 (the native Python binding, no gRPC server) offers
for it on ArduSub (checked against the simulator's emulator and the real ArduSub SITL firmware;
``docs/vehicle-link.md`` has the table):

* connection, discovery and its own GCS HEARTBEAT: MAVSDK's core (``Mavsdk``,
  ``add_any_connection``, the system of ``target_system``);
* flight modes: the Action plugin cannot set ArduSub's ("Cannot translate flight mode to
  ArduPilot mode, for MAV_TYPE: 12") and Telemetry reads them as UNKNOWN; MAVSDK's answer is
  raw MAVLink, the **MavlinkDirect** plugin;
* HEARTBEAT ``system_status``/``custom_mode``, SCALED_PRESSURE2, RC_CHANNELS, SERVO_OUTPUT_RAW,
  STATUSTEXT, RC_CHANNELS_OVERRIDE: not in Telemetry/ManualControl either (ManualControl's
  MANUAL_CONTROL goes through ArduSub's pilot gain: ±200 µs, half our authority, and it has
  no release); MavlinkDirect carries them all;
* parameters (RC_OVERRIDE_TIME), arming, stream intervals: the Param and Action plugins work,
  but with their own retry and confirm rules; the same requests over MavlinkDirect keep ours.

So every message goes through MavlinkDirect, and :class:`MavsdkTransport` turns it into the
frames the pymavlink backend parses (:mod:`rovapp.vehicle.mavsdk_codec`). :class:`MavsdkLink`
is :class:`~rovapp.vehicle.link.VehicleLink` on that transport: heartbeat and boot waits,
modes confirmed by HEARTBEAT, arming with retries, the RC_OVERRIDE_TIME check, stream requests,
RC override and the stop sequence are the same code on both backends, and so are their tests.

What MAVSDK cannot do is refused at config check (``[vehicle]``): signing (MAVSDK-Python 4.1
has no signing API) and ``udpin`` (MavlinkDirect does not say which address a message came
from, so the peer lock of ``docs/security.md`` cannot be kept).
"""

from __future__ import annotations

import asyncio
import concurrent.futures
import contextlib
from typing import Any

import structlog
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from rovapp.bus import Bus
from rovapp.clock import Clock
from rovapp.vehicle.config import VehicleConfig
from rovapp.vehicle.errors import LinkOpenError
from rovapp.vehicle.link import VehicleLink
from rovapp.vehicle.mavsdk_codec import DirectMessage, FrameCodecError, FrameEncoder, decode_frames
from rovapp.vehicle.transports import Transport, TransportClosedError, parse_uri

__all__ = ["MavsdkLink", "MavsdkTransport", "mavsdk_url"]

_LOG_EVERY = 100  # unconvertible messages: log the first, then every 100th


def mavsdk_url(connection: str) -> str:
    """Translate our connection URI to MAVSDK's (``udpout:h:p`` -> ``udpout://h:p`` etc.)."""
    ep = parse_uri(connection)
    if ep.kind == "serial":
        return f"serial://{ep.host}:{ep.port}"
    if ep.kind == "tcp":
        return f"tcpout://{ep.host}:{ep.port}"
    if ep.kind in ("udpin", "udpout"):
        return f"{ep.kind}://{ep.host}:{ep.port}"
    raise LinkOpenError(connection, OSError(0, "the MAVSDK backend cannot use in-memory ends"))


class MavsdkTransport:
    """A :class:`~rovapp.vehicle.transports.Transport` whose bytes travel through MAVSDK.

    ``recv()`` returns one MAVLink frame per message MAVSDK received from the autopilot's
    system (``target_system``); ``send()`` hands each frame of ``data`` to MavlinkDirect.
    Until MAVSDK has discovered the autopilot, our frames are dropped (counted in
    :attr:`dropped_before_discovery`): MAVSDK's own HEARTBEAT, with our ids, is what makes an
    ArduSub or a BlueOS router start talking to us.

    Args:
        config: the ``[vehicle]`` section (connection, our ids, the autopilot's sysid).
        log: a structlog logger.
    """

    def __init__(self, config: VehicleConfig, *, log: Any = None) -> None:
        self.config = config
        self.log = log if log is not None else structlog.get_logger("rovapp.vehicle.mavsdk")
        self._mavsdk: Any = None
        self._direct: Any = None  # mavsdk.plugins.mavlink_direct.MavlinkDirect (sync API)
        self._handle: Any = None
        self._queue: asyncio.Queue[Any] = asyncio.Queue()
        self._sender: concurrent.futures.ThreadPoolExecutor | None = None
        self._encoder = FrameEncoder()
        self._parser = mavlink.MAVLink(None)
        self._parser.robust_parsing = True
        self._closed = False
        self.received = 0
        self.sent = 0
        self.unconvertible = 0
        self.send_failures = 0
        self.dropped_before_discovery = 0

    async def open(self) -> MavsdkTransport:
        """Start MAVSDK on the connection (it sends its HEARTBEAT from now on).

        Raises:
            LinkOpenError: MAVSDK cannot open the connection (bad URL, port in use, no device).
        """
        # Imported here: loading the MAVSDK C library costs time and is only needed when chosen.
        from mavsdk.asyncio import Configuration, Mavsdk, MavsdkConnectionError  # noqa: PLC0415

        cfg = Configuration.create_manual(
            self.config.source_system, self.config.source_component, True
        )
        self._mavsdk = Mavsdk(cfg)
        try:
            await self._mavsdk.add_any_connection(mavsdk_url(self.config.connection))
        except MavsdkConnectionError as exc:
            self._mavsdk.destroy()
            self._mavsdk = None
            raise LinkOpenError(self.config.connection, OSError(0, f"MAVSDK: {exc}")) from exc
        # One thread for every send: frames leave in the order they were given (the stop
        # sequence's neutral frames before its disarm), and MAVSDK's call never blocks the loop.
        self._sender = concurrent.futures.ThreadPoolExecutor(1, thread_name_prefix="mavsdk-send")
        return self

    async def _discover(self) -> None:
        """Wait (as long as it takes) for MAVSDK to discover ``target_system``; subscribe to it."""
        from mavsdk.plugins.mavlink_direct import MavlinkDirect  # noqa: PLC0415

        assert self._mavsdk is not None
        loop = asyncio.get_running_loop()
        events = self._mavsdk.on_new_system()
        try:
            pending = asyncio.ensure_future(anext(events))
            await asyncio.sleep(0)  # let the subscription register before the first look
            system = None
            while system is None:
                for candidate in await self._mavsdk.get_systems():
                    if await candidate.get_system_id() == self.config.target_system:
                        system = candidate
                        break
                else:
                    await pending
                    pending = asyncio.ensure_future(anext(events))
        finally:
            pending.cancel()
            with contextlib.suppress(asyncio.CancelledError, StopAsyncIteration):
                await pending
            await events.aclose()
        self._direct = MavlinkDirect(system._system)

        def on_message(message: Any, _user_data: Any) -> None:  # MAVSDK's callback thread
            loop.call_soon_threadsafe(self._queue.put_nowait, message)

        self._handle = self._direct.subscribe_message("", on_message)
        self.log.info("MAVSDK discovered the autopilot", system=self.config.target_system)

    async def recv(self) -> bytes:
        """The next autopilot message as a MAVLink frame (waits for discovery first).

        Raises:
            TransportClosedError: the transport was closed.
        """
        if self._closed:
            raise TransportClosedError("MAVSDK transport closed")
        if self._direct is None:
            await self._discover()
        while True:
            message = await self._queue.get()
            if message is None:
                raise TransportClosedError("MAVSDK transport closed")
            self.received += 1
            try:
                return self._encoder.frame(
                    DirectMessage(
                        message.message_name,
                        message.system_id,
                        message.component_id,
                        message.target_system_id,
                        message.target_component_id,
                        message.fields_json,
                    )
                )
            except FrameCodecError as exc:
                self.unconvertible += 1
                if self.unconvertible % _LOG_EVERY == 1:
                    self.log.warning(
                        "MAVSDK message not convertible", error=str(exc), count=self.unconvertible
                    )

    async def send(self, data: bytes) -> None:
        """Send every MAVLink frame in ``data`` through MavlinkDirect, in order.

        A message MAVSDK refuses is counted and logged, not raised: like a UDP datagram to an
        absent peer, the link's own timeouts notice what never arrives.

        Raises:
            TransportClosedError: the transport was closed.
        """
        if self._closed or self._sender is None:
            raise TransportClosedError("MAVSDK transport closed")
        if self._direct is None:
            self.dropped_before_discovery += 1
            return
        from mavsdk.plugins.mavlink_direct import MavlinkMessage  # noqa: PLC0415

        loop = asyncio.get_running_loop()
        for msg in decode_frames(self._parser, data):
            out = MavlinkMessage(
                msg.message_name,
                msg.system_id,
                msg.component_id,
                msg.target_system_id,
                msg.target_component_id,
                msg.fields_json,
            )
            try:
                await loop.run_in_executor(self._sender, self._direct.send_message, out)
            except Exception as exc:  # MavlinkDirectError and the C library's refusals
                self.send_failures += 1
                if self.send_failures % _LOG_EVERY == 1:
                    self.log.warning(
                        "MAVSDK refused a message",
                        message=msg.message_name,
                        error=str(exc),
                        count=self.send_failures,
                    )
            else:
                self.sent += 1

    async def aclose(self) -> None:
        """Unsubscribe, stop the send thread and release MAVSDK. Idempotent."""
        if self._closed:
            return
        self._closed = True
        self._queue.put_nowait(None)  # wakes a reader still waiting
        if self._direct is not None and self._handle is not None:
            self._direct.unsubscribe_message(self._handle)
            self._handle = None
        if self._sender is not None:
            # Off the loop: a send still in MAVSDK's hands finishes first (its frame is out).
            await asyncio.get_running_loop().run_in_executor(None, self._sender.shutdown)
            self._sender = None
        if self._direct is not None:
            self._direct.destroy()
            self._direct = None
        if self._mavsdk is not None:
            self._mavsdk.destroy()
            self._mavsdk = None

    def __repr__(self) -> str:
        return (
            f"<MavsdkTransport {self.config.connection} rx={self.received} tx={self.sent}"
            f" unconvertible={self.unconvertible} send_failures={self.send_failures}>"
        )


class MavsdkLink(VehicleLink):
    """:class:`~rovapp.vehicle.link.VehicleLink` over a :class:`MavsdkTransport`.

    Same lifecycle, commands, status and bus output as the pymavlink backend (module
    docstring); only the transport differs, and it is always opened here (no ``transport=``).
    """

    def __init__(self, config: VehicleConfig, bus: Bus, clock: Clock, *, log: Any = None) -> None:
        super().__init__(config, bus, clock, log=log)

    async def __aenter__(self) -> MavsdkLink:
        transport = MavsdkTransport(self.config, log=self.log)
        await transport.open()
        self._transport = self._owned = transport
        await super().__aenter__()
        return self

    @property
    def mavsdk(self) -> MavsdkTransport | None:
        """The MAVSDK transport (its counters), once entered."""
        transport: Transport | None = self._transport
        return transport if isinstance(transport, MavsdkTransport) else None

    def __repr__(self) -> str:
        return f"<MavsdkLink {self.config.connection} up={self.link_up} {self.mavsdk!r}>"
