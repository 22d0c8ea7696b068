"""The pymavlink backend on asyncio: one connection, its heartbeat, commands and fan-out.

:class:`VehicleLink` is an async context manager. Entering it opens the transport (or takes an
injected one) and starts three named tasks it owns: ``vehicle.link.reader`` (decode, dispatch,
publish), ``vehicle.link.heartbeat`` (our 1 Hz HEARTBEAT) and ``vehicle.link.monitor``
(autopilot heartbeat loss, stream requests on every link-up). Leaving it cancels and awaits
them and closes the transport. The output stage runs *inside* the ``async with`` so that on
shutdown its neutral frames and disarm still have a live reader to collect the ACK.

Telemetry is decoded once and fanned out on the bus (``Topics.TELEMETRY``, ``Topics.ATTITUDE``,
``Topics.VEHICLE``): one subscription per stream, however many consumers. The simulator's
ground truth (DEBUG_VECT ``GT_NED`` / ``GT_WALL``, sim only) becomes ``Topics.GROUND_TRUTH`` for
recording; nothing in the control path subscribes to it.
"""

from __future__ import annotations

import asyncio
import contextlib
import math
from collections import deque
from collections.abc import Callable
from types import TracebackType
from typing import Any, TypeVar

import structlog

from rovapp.bus import Bus
from rovapp.clock import Clock, next_tick
from rovapp.messages import Attitude, MavlinkTelemetry, SimTruth, Topics, VehicleStatus
from rovapp.safety.signing import check_signing_mismatch, enable_signing, load_signing_key
from rovapp.tasks import TaskSet
from rovapp.vehicle.commands import LinkCommands
from rovapp.vehicle.config import VehicleConfig
from rovapp.vehicle.errors import CommandTimeoutError, LinkOpenError
from rovapp.vehicle.session import (
    AutopilotState,
    MavlinkSession,
    message_id,
    numeric_fields,
)
from rovapp.vehicle.transports import (
    OwnedTransport,
    PeerLock,
    Transport,
    TransportClosedError,
    UdpTransport,
    open_transport,
    parse_peer,
    parse_uri,
)

__all__ = ["LINK_MESSAGES", "VehicleLink", "wait_with_clock"]

T = TypeVar("T")

#: Messages the link decodes whatever ``[vehicle] telemetry`` lists: its own state machine
#: HEARTBEAT system_status values of an autopilot that has finished booting.
_READY_STATES = frozenset({3, 4})  # MAV_STATE_STANDBY, MAV_STATE_ACTIVE
#: (HEARTBEAT, COMMAND_ACK, STATUSTEXT), Topics.ATTITUDE, the simulator's ground truth
#: (DEBUG_VECT) and parameter reads (PARAM_VALUE, for :attr:`VehicleLink.listeners`).
LINK_MESSAGES: frozenset[str] = frozenset(
    {"HEARTBEAT", "COMMAND_ACK", "STATUSTEXT", "ATTITUDE", "DEBUG_VECT", "PARAM_VALUE"}
)

_MONITOR_PERIOD_S = 0.1
_RELOCK_GRACE_S = 1.0  # udpin: how long the link is down before another address may take over


async def wait_with_clock(fut: asyncio.Future[T], timeout_s: float, clock: Clock) -> T | None:
    """Wait for ``fut`` at most ``timeout_s`` of ``clock`` time; ``None`` on timeout.

    ``asyncio.wait_for`` would time out on the loop's wall clock, which never moves under a
    :class:`~rovapp.clock.VirtualClock`; this races the future against a clock sleep instead.
    """
    if fut.done():
        return fut.result()
    sleeper: asyncio.Future[None] = asyncio.ensure_future(clock.sleep(timeout_s))
    try:
        waiting: set[asyncio.Future[Any]] = {fut, sleeper}
        await asyncio.wait(waiting, return_when=asyncio.FIRST_COMPLETED)
    finally:
        sleeper.cancel()
        with contextlib.suppress(asyncio.CancelledError):
            await sleeper
    return fut.result() if fut.done() and not fut.cancelled() else None


class VehicleLink(LinkCommands):
    """The MAVLink connection to ArduSub.

    Args:
        config: the ``[vehicle]`` section.
        bus: where status and telemetry are published.
        clock: time source for every timeout and rate.
        transport: an already open transport (tests, lockstep); default: open
            ``config.connection`` on entry.
        log: a structlog logger (default: ``rovapp.vehicle``).
    """

    def __init__(
        self,
        config: VehicleConfig,
        bus: Bus,
        clock: Clock,
        *,
        transport: Transport | None = None,
        log: Any = None,
    ) -> None:
        self.config = config
        self.bus = bus
        self.clock = clock
        self.log = log if log is not None else structlog.get_logger("rovapp.vehicle")
        self.session = MavlinkSession(
            source_system=config.source_system,
            source_component=config.source_component,
            target_system=config.target_system,
            target_component=config.target_component,
            heartbeat_timeout_s=config.heartbeat_timeout_s,
            silence_timeout_s=config.silence_timeout_s,
            # What this link and its readers use; the rest of ArduSub's ~100 messages a
            # second (AHRS2, VIBRATION, NAMED_VALUE_FLOAT, ...) is framed, counted, not decoded.
            decode={*LINK_MESSAGES, *config.telemetry},
        )
        # Resolved once here so a misspelt stream name fails before anything is opened.
        self._stream_ids = {name: message_id(name) for name in config.streams}
        self._telemetry = frozenset(config.telemetry)
        self._transport = transport
        self._owned: OwnedTransport | None = None
        self._probe_key: bytes | None = None  # the signing key, for the udpin peer check
        self._tasks = TaskSet(self.log, "vehicle task failed")
        self._acks: dict[int, asyncio.Future[int]] = {}
        self._command_locks: dict[int, asyncio.Lock] = {}
        self._heartbeat_waiters: list[asyncio.Future[None]] = []
        self.statustext: deque[tuple[float, int, str]] = deque(maxlen=50)
        self._gt_ned: tuple[int, tuple[float, float, float]] | None = None
        self._was_up = False
        self.link_losses = 0
        self.streams_requested = 0
        self.sent_frames = 0
        #: Called with every decoded autopilot message and its stamp (e.g. :func:`read_param`):
        #: :data:`LINK_MESSAGES` and the ``telemetry`` names.
        self.listeners: list[Callable[[Any, float], None]] = []

    # -- lifecycle ------------------------------------------------------------------------------
    name = "vehicle.link"

    async def run(self, ready: asyncio.Event | None = None) -> None:
        """Service form (``rovapp.app``): open, ``ready`` at the first HEARTBEAT, close on cancel.

        On cancellation the link lingers up to ``command_timeout_s`` (clock time) while a
        command is still waiting for its ACK, so an output stage cancelled at the same moment
        can still see its disarm acknowledged.
        """
        async with self:
            try:
                while not self.link_up:
                    await self._next_heartbeat(1.0)
                    check_signing_mismatch(self.session, self.clock.now(), self.config)
                if ready is not None:
                    ready.set()
                await asyncio.Event().wait()  # until cancelled
            finally:
                await self._linger()

    async def _linger(self) -> None:
        # Two scheduling passes: an output stage cancelled in the same step as this task gets
        # to send its neutral frames and disarm (and register the disarm's ACK) first.
        for _ in range(2):
            with contextlib.suppress(asyncio.CancelledError):
                await asyncio.sleep(0)
        pending = [fut for fut in self._acks.values() if not fut.done()]
        # On the link's clock, not the loop's: in lockstep a wall-clock linger would let the
        # simulation run on for many simulated seconds while the app is half shut down.
        deadline = self.clock.now() + self.config.command_timeout_s
        for fut in pending:
            remaining = deadline - self.clock.now()
            if remaining <= 0:
                break
            with contextlib.suppress(asyncio.CancelledError):
                await wait_with_clock(fut, remaining, self.clock)

    async def __aenter__(self) -> VehicleLink:
        if self.config.signing_key_file:
            # Before any byte moves: a bad key file refuses to start (SigningKeyError).
            enable_signing(self.session, self.config)
            self._probe_key = load_signing_key(self.config.signing_key_file)
        if self._transport is None:
            try:
                self._owned = await open_transport(self.config.connection, lock=self._peer_lock())
            except OSError as exc:  # port in use, no such device, permission: the user's to fix
                raise LinkOpenError(self.config.connection, exc) from exc
            self._transport = self._owned
        self._tasks.spawn(self._reader(), "vehicle.link.reader")
        self._tasks.spawn(self._heartbeat_loop(), "vehicle.link.heartbeat")
        self._tasks.spawn(self._monitor(), "vehicle.link.monitor")
        return self

    async def __aexit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        await self.aclose()

    async def aclose(self) -> None:
        """Stop the link's tasks and close the transport it opened. Idempotent."""
        await self._tasks.cancel()
        for ack in self._acks.values():
            ack.cancel()
        for waiter in self._heartbeat_waiters:
            waiter.cancel()
        if self._owned is not None:
            await self._owned.aclose()
            self._owned = None

    def _peer_lock(self) -> PeerLock | None:
        # udpin only: udpout, TCP and serial talk to one address by construction.
        if parse_uri(self.config.connection).kind != "udpin":
            return None
        return PeerLock(
            self.carries_autopilot_heartbeat,
            pinned=parse_peer(self.config.peer) if self.config.peer else None,
            # A re-lock needs the link lost, and lost for a second already: the output stage
            # and the supervisor (who poll link_up) have reacted, so a stranger can only take
            # over what the failsafes have given up (docs/vehicle-link.md, "udpin peer").
            relock_after_s=self.config.heartbeat_timeout_s + _RELOCK_GRACE_S,
            may_relock=lambda: not self.link_up,
            now=self.clock.now,
            log=self.log,
        )

    def carries_autopilot_heartbeat(self, data: bytes) -> bool:
        """True when ``data``, parsed on its own, is clean MAVLink with the autopilot's HEARTBEAT.

        The ``udpin`` peer check (:class:`~rovapp.vehicle.transports.PeerLock`): a datagram
        from an address not trusted yet is parsed by a throw-away session, so that neither its
        frames nor a partial frame it ends with reach :attr:`session` (pymavlink would carry
        the partial frame over into the next datagram and swallow the autopilot's frames). It
        passes only with a HEARTBEAT of a submarine from ``target_system``/``target_component``
        (what makes :attr:`autopilot`), no undecodable bytes and no partial frame; on a signed
        link the HEARTBEAT must carry our key's signature (the replay rules apply once the
        datagram reaches the session).
        """
        cfg = self.config
        probe = MavlinkSession(
            source_system=cfg.source_system,
            source_component=cfg.source_component,
            target_system=cfg.target_system,
            target_component=cfg.target_component,
            decode=(),  # HEARTBEAT only: other frames are framed, not decoded
        )
        if self._probe_key is not None:
            probe.enable_signing(
                self._probe_key,
                link_id=cfg.signing_link_id,
                timestamp=0,  # the HMAC alone: the probe has no stream history to judge by
                accept_unsigned=cfg.signing_accept_unsigned,
            )
        probe.receive(data, 0.0)
        leftover = probe._rx.buf_len()  # pymavlink's count of buffered, unparsed bytes
        return probe.autopilot is not None and not probe.bad_frames and not leftover

    # -- state ----------------------------------------------------------------------------------
    @property
    def peer_lock(self) -> PeerLock | None:
        """The ``udpin`` transport's peer lock (peer, counters); ``None`` on other transports."""
        transport = self._transport
        return transport.lock if isinstance(transport, UdpTransport) else None

    @property
    def stranger_datagrams(self) -> int:
        """Datagrams dropped because they came from another address than the peer (udpin)."""
        lock = self.peer_lock
        return 0 if lock is None else lock.strangers

    @property
    def link_up(self) -> bool:
        """True while the autopilot's HEARTBEAT is fresh."""
        return self.session.link_up(self.clock.now())

    @property
    def autopilot(self) -> AutopilotState | None:
        """The last autopilot HEARTBEAT's content."""
        return self.session.autopilot

    def status(self) -> VehicleStatus:
        """The current :class:`VehicleStatus` (also published on ``Topics.VEHICLE``)."""
        state = self.session.autopilot
        now = self.clock.now()
        if state is None:
            return VehicleStatus(now, False, "UNKNOWN", -1, False)
        return VehicleStatus(now, state.armed, state.mode, state.custom_mode, self.link_up)

    async def wait_heartbeat(self, timeout_s: float) -> AutopilotState:
        """Wait until an autopilot HEARTBEAT has been seen (returns at once if it was).

        Raises:
            CommandTimeoutError: none within ``timeout_s``.
        """
        deadline = self.clock.now() + timeout_s
        while not self.link_up:
            remaining = deadline - self.clock.now()
            if remaining <= 0 or not await self._next_heartbeat(remaining):
                raise CommandTimeoutError("autopilot HEARTBEAT", timeout_s, 1)
        state = self.session.autopilot
        assert state is not None
        return state

    async def wait_booted(self, timeout_s: float) -> bool:
        """Wait until the autopilot's HEARTBEAT says it is ready (STANDBY or ACTIVE).

        ArduSub sends HEARTBEATs from its first second, with ``system_status`` CRITICAL until
        its initialisation is done (measured on SITL: ~1.8 s after boot, when the barometer
        calibration completes); a mode that needs depth is refused before that ("Depth sensor
        is not connected"). Returns False when ``timeout_s`` passes first (a failsafe keeps it
        CRITICAL too: the caller's command then says why).
        """
        deadline = self.clock.now() + timeout_s
        while True:
            state = self.session.autopilot
            if state is not None and state.system_status in _READY_STATES:
                return True
            remaining = deadline - self.clock.now()
            if remaining <= 0 or not await self._next_heartbeat(remaining):
                return False

    # -- sending --------------------------------------------------------------------------------
    async def send(self, data: bytes) -> None:
        """Send raw bytes on the link.

        Raises:
            TransportClosedError: the transport is closed.
        """
        if self._transport is None:
            raise TransportClosedError("vehicle link not open")
        await self._transport.send(data)
        self.sent_frames += 1

    async def send_rc_override(self, channels: list[int]) -> None:
        """Send one RC_CHANNELS_OVERRIDE (8-18 values, 65535 = untouched)."""
        await self.send(self.session.rc_override(channels))

    async def command(
        self,
        what: str,
        command_id: int,
        build: Callable[[int], bytes],
        *,
        timeout_s: float | None = None,
        retries: int | None = None,
    ) -> int:
        """Send a command built by ``build(confirmation)`` until its COMMAND_ACK arrives.

        Returns:
            The MAV_RESULT code of the ACK.

        Raises:
            CommandTimeoutError: no ACK after ``1 + retries`` sends.
        """
        timeout_s = self.config.command_timeout_s if timeout_s is None else timeout_s
        retries = self.config.command_retries if retries is None else retries
        lock = self._command_locks.setdefault(command_id, asyncio.Lock())
        async with lock:
            loop = asyncio.get_running_loop()
            for attempt in range(retries + 1):
                fut: asyncio.Future[int] = loop.create_future()
                self._acks[command_id] = fut
                try:
                    # MAVLink: confirmation counts the retransmissions of the same command.
                    await self.send(build(min(attempt, 255)))
                    result = await wait_with_clock(fut, timeout_s, self.clock)
                finally:
                    if self._acks.get(command_id) is fut:
                        del self._acks[command_id]
                if result is not None:
                    return result
                self.log.warning("no COMMAND_ACK", what=what, attempt=attempt + 1)
        raise CommandTimeoutError(what, timeout_s, retries + 1)

    async def _next_heartbeat(self, timeout_s: float) -> bool:
        fut: asyncio.Future[None] = asyncio.get_running_loop().create_future()
        self._heartbeat_waiters.append(fut)
        try:
            await wait_with_clock(fut, timeout_s, self.clock)
        finally:
            with contextlib.suppress(ValueError):
                self._heartbeat_waiters.remove(fut)
        return fut.done() and not fut.cancelled()

    # -- tasks ----------------------------------------------------------------------------------
    async def _reader(self) -> None:
        assert self._transport is not None
        while True:
            try:
                data = await self._transport.recv()
            except ConnectionError:  # TransportClosedError, or the simulator's memory end closing
                self.log.warning("vehicle transport closed")
                return
            now = self.clock.now()
            for msg in self.session.receive(data, now):
                self._dispatch(msg, now)

    def _dispatch(self, msg: Any, now: float) -> None:
        kind = msg.get_type()
        if kind == "HEARTBEAT":
            if self.session.autopilot is not None and self.session.autopilot.stamp == now:
                self.bus.publish(Topics.VEHICLE, self.status())
                waiters, self._heartbeat_waiters = self._heartbeat_waiters, []
                for fut in waiters:
                    if not fut.done():
                        fut.set_result(None)
        elif kind == "COMMAND_ACK":
            if self.session.is_ack_for_us(msg):
                ack = self._acks.get(int(msg.command))
                if ack is not None and not ack.done():
                    ack.set_result(int(msg.result))
        elif kind == "STATUSTEXT":
            self.statustext.append((now, int(msg.severity), str(msg.text)))
            self.log.info("autopilot says", severity=int(msg.severity), text=str(msg.text))
        elif kind == "ATTITUDE":
            self.bus.publish(Topics.ATTITUDE, Attitude(now, msg.roll, msg.pitch, msg.yaw))
        elif kind == "DEBUG_VECT":
            self._ground_truth(msg, now)
        if kind in self._telemetry:
            self.bus.publish(Topics.TELEMETRY, MavlinkTelemetry(now, kind, numeric_fields(msg)))
        for listener in list(self.listeners):
            listener(msg, now)

    def _ground_truth(self, msg: Any, now: float) -> None:
        # The emulator sends GT_NED, then GT_WALL with the same time_usec: one SimTruth per
        # pair (docs/simulator-endpoints.md). Only recorded: no behaviour or failsafe reads it.
        name, usec = str(msg.name), int(msg.time_usec)
        if name == "GT_NED":
            self._gt_ned = (usec, (float(msg.x), float(msg.y), float(msg.z)))
        elif name == "GT_WALL":
            ned = self._gt_ned
            nan = math.nan
            position = ned[1] if ned is not None and ned[0] == usec else (nan, nan, nan)
            truth = SimTruth(now, usec / 1e6, round(msg.y), round(msg.x), float(msg.z), position)
            self.bus.publish(Topics.GROUND_TRUTH, truth)

    async def _heartbeat_loop(self) -> None:
        period = 1.0 / self.config.heartbeat_rate_hz
        while True:
            try:
                await self.send(self.session.heartbeat())
            except ConnectionError:
                return
            # the shared tick grid: the heartbeat leaves on a wake-up other loops share
            await self.clock.sleep_until(next_tick(self.clock.now(), period))

    async def _monitor(self) -> None:
        while True:
            up = self.link_up
            if up != self._was_up:
                self._was_up = up
                self.bus.publish(Topics.VEHICLE, self.status())
                if up:
                    self.log.info("autopilot link up", autopilot=repr(self.session))
                    if self._stream_ids:
                        # ArduSub forgets SET_MESSAGE_INTERVAL on reboot: ask on every link-up.
                        self._tasks.spawn(self._request_streams_task(), "vehicle.link.streams")
                else:
                    self.link_losses += 1
                    self.log.error(
                        "autopilot heartbeat lost", timeout_s=self.config.heartbeat_timeout_s
                    )
            await self.clock.sleep_until(next_tick(self.clock.now(), _MONITOR_PERIOD_S))

    async def _request_streams_task(self) -> None:
        with contextlib.suppress(ConnectionError):
            await self.request_streams()

    def __repr__(self) -> str:
        lock = self.peer_lock
        peer = "" if lock is None else f" {lock!r}"
        return f"<VehicleLink {self.config.connection} up={self.link_up}{peer} {self.session!r}>"
