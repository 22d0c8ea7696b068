"""MAVLink clients of the SITL firmware: the GCS pilot, the observer, rovapp's stand-in.

See :mod:`rovapp.testing_sitl` for the whole picture.
"""

from __future__ import annotations

import contextlib
import math
import queue
import select
import socket
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from types import TracebackType
from typing import Any, Protocol, Self, TypeVar

from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from rovapp.sim.sitl.instances import SitlError
from rovapp.testing_sitl.firmware import (
    NEUTRAL_PWM,
    RC_IGNORE,
    RC_RELEASE,
    ROVAPP_CHANNELS,
    VEHICLE_IDS,
    SitlTimeoutError,
    accepts,
)
from rovapp.vehicle.session import ARDUSUB_MODES

_MAV_RESULT_ACCEPTED = 0
_MAV_RESULT_TEMPORARILY_REJECTED = 1
_MAV_RESULT_FAILED = 4
_JOYSTICK_GAIN = 0.5  # ArduSub's JS_GAIN_DEFAULT
_T = TypeVar("_T")


class _Stamped(Protocol):
    @property
    def t(self) -> float: ...


_S = TypeVar("_S", bound=_Stamped)


@dataclass(frozen=True)
class Sample:
    """One received RC_CHANNELS (chan1..8) or SERVO_OUTPUT_RAW (servo1..6) message.

    Attributes:
        t: wall-clock time of receipt (time.time()).
        values: the channel values, index 0 = channel 1.
        boot_ms: the firmware's timestamp (ms since boot).
    """

    t: float
    values: tuple[int, ...]
    boot_ms: int

    def channel(self, number: int) -> int:
        """The value of 1-based channel ``number``."""
        return self.values[number - 1]


@dataclass(frozen=True)
class HeartbeatSample:
    """One received HEARTBEAT of the vehicle."""

    t: float
    armed: bool
    custom_mode: int
    base_mode: int
    system_status: int

    @property
    def mode(self) -> str:
        """The ArduSub mode name (or ``"MODE<n>"``)."""
        for name, number in ARDUSUB_MODES.items():
            if number == self.custom_mode:
                return name
        return f"MODE{self.custom_mode}"


@dataclass(frozen=True)
class StatusText:
    """One received STATUSTEXT."""

    t: float
    severity: int
    text: str


@dataclass(frozen=True)
class CommandAck:
    """The outcome of one COMMAND_LONG.

    Attributes:
        command: the MAV_CMD.
        result: the COMMAND_ACK's MAV_RESULT.
        sent_at: wall-clock time the command was sent.
        acked_at: wall-clock time the COMMAND_ACK arrived.
    """

    command: int
    result: int
    sent_at: float
    acked_at: float

    @property
    def accepted(self) -> bool:
        """MAV_RESULT_ACCEPTED."""
        return self.result == _MAV_RESULT_ACCEPTED


def manual_control_pwm(value: int, *, throttle: bool = False) -> int:
    """The RC value ArduSub reports for a MANUAL_CONTROL axis at the default pilot gain 0.5.

    x, y and r map to ``1500 + 0.2·value``; z (0..1000, 500 neutral) to ``1500 + 0.4·(z-500)``.
    """
    scale = 400 * _JOYSTICK_GAIN  # ±1000 → ±200 µs
    if throttle:
        return round(NEUTRAL_PWM + 2 * scale * (value - 500) / 1000)
    return round(NEUTRAL_PWM + scale * value / 1000)


# --------------------------------------------------------------------------------------------
# Clients


@dataclass
class _Periodic:
    period: float
    send: Callable[[], None]
    due: float


class MavClient:
    """A pymavlink TCP client with its own thread: reads the link, runs periodic senders.

    Subclasses override :meth:`_on_message` (called in the client's thread) and add periodic
    senders with :meth:`_every`. Sends from any thread are serialised.

    Args:
        port: the TCP port on 127.0.0.1.
        source_system: our sysid.
        source_component: our component id.
        connect_timeout: bound on the connect (s).
        name: thread name prefix, for debugging.
    """

    def __init__(
        self,
        port: int,
        *,
        source_system: int,
        source_component: int,
        connect_timeout: float = 10.0,
        name: str = "mav",
    ) -> None:
        self.port = port
        self.source_system = source_system
        self.source_component = source_component
        self.connect_timeout = connect_timeout
        self._name = name
        self._conn: Any = None
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._send_lock = threading.Lock()
        self._tasks_lock = threading.Lock()
        self._tasks: dict[str, _Periodic] = {}
        self._acks: queue.Queue[tuple[float, Any]] = queue.Queue()
        self._command_lock = threading.Lock()
        self._param_values: queue.Queue[Any] = queue.Queue()
        self._param_lock = threading.Lock()
        self._wake_r: socket.socket | None = None
        self._wake_w: socket.socket | None = None
        #: Why the thread ended early (the link closed, an exception), or None.
        self.error: BaseException | None = None
        #: Frames received, and undecodable ones (the firmware's console text at boot).
        self.received = 0
        self.bad_data = 0

    # -- lifecycle

    def start(self) -> Self:
        """Connect and start the thread.

        Raises:
            SitlError: the port does not accept within ``connect_timeout``.
        """
        if self._thread is not None:
            raise SitlError(f"{self._name} already started")
        deadline = time.monotonic() + self.connect_timeout
        while not accepts(self.port):
            if time.monotonic() > deadline:
                raise SitlTimeoutError(f"127.0.0.1:{self.port} not accepting")
            time.sleep(0.05)
        conn = mavutil.mavlink_connection(
            f"tcp:127.0.0.1:{self.port}",
            source_system=self.source_system,
            source_component=self.source_component,
            retries=0,
        )
        # Pin this connection to MAVLink 2 (see the module docstring).
        conn.mav = mavlink2.MAVLink(
            conn, srcSystem=self.source_system, srcComponent=self.source_component
        )
        conn.mav.robust_parsing = True
        conn.WIRE_PROTOCOL_VERSION = "2.0"
        conn.first_byte = False
        self._conn = conn
        self._wake_r, self._wake_w = socket.socketpair()
        self._wake_r.setblocking(False)
        self._stop.clear()
        self._on_start()
        self._thread = threading.Thread(
            target=self._run, name=f"{self._name}:{self.port}", daemon=True
        )
        self._thread.start()
        return self

    def stop(self) -> None:
        """Stop the thread (bounded join) and close the link; idempotent."""
        self._stop.set()
        self._wake()
        thread, self._thread = self._thread, None
        if thread is not None and thread is not threading.current_thread():
            thread.join(timeout=5.0)
        conn, self._conn = self._conn, None
        if conn is not None:
            with contextlib.suppress(OSError):
                conn.close()
        for sock in (self._wake_r, self._wake_w):
            if sock is not None:
                sock.close()
        self._wake_r = self._wake_w = None

    @property
    def alive(self) -> bool:
        """Whether the client's thread is running."""
        return self._thread is not None and self._thread.is_alive()

    def __enter__(self) -> Self:
        return self.start()

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.stop()

    # -- sending

    @property
    def mav(self) -> Any:
        """The pymavlink codec (``mavlink2.MAVLink``) for building messages."""
        if self._conn is None:
            raise SitlError(f"{self._name} is not connected")
        return self._conn.mav

    def send(self, msg: Any) -> float:
        """Send one pymavlink message; returns the wall-clock send time."""
        conn = self._conn
        if conn is None:
            raise SitlError(f"{self._name} is not connected")
        with self._send_lock:
            now = time.time()
            conn.mav.send(msg)
        return now

    def command_long(
        self,
        command: int,
        *params: float,
        target: tuple[int, int] = VEHICLE_IDS,
        timeout: float = 3.0,
    ) -> CommandAck:
        """Send COMMAND_LONG and wait (bounded) for its COMMAND_ACK.

        Raises:
            SitlTimeoutError: no COMMAND_ACK for ``command`` within ``timeout``.
        """
        p = [float(v) for v in params][:7]
        p += [0.0] * (7 - len(p))
        with self._command_lock:
            while True:  # drop stale ACKs
                try:
                    self._acks.get_nowait()
                except queue.Empty:
                    break
            msg = self.mav.command_long_encode(target[0], target[1], command, 0, *p)
            sent = self.send(msg)
            deadline = time.monotonic() + timeout
            while (left := deadline - time.monotonic()) > 0:
                try:
                    t, ack = self._acks.get(timeout=left)
                except queue.Empty:
                    break
                if ack.command == command:
                    return CommandAck(command, int(ack.result), sent, t)
        raise SitlTimeoutError(f"no COMMAND_ACK for command {command} within {timeout} s")

    def set_message_interval(self, message_id: int, rate_hz: float) -> CommandAck:
        """MAV_CMD_SET_MESSAGE_INTERVAL for this link (``rate_hz`` 0 = stop, -1 = default)."""
        if rate_hz == 0:
            interval = -1  # MAVLink: -1 disables the stream
        elif rate_hz < 0:
            interval = 0  # MAVLink: 0 restores the default rate
        else:
            interval = round(1e6 / rate_hz)
        return self.command_long(
            mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL, float(message_id), float(interval)
        )

    def _param_exchange(self, name: str, send: Callable[[], object], timeout: float) -> float:
        with self._param_lock:
            while True:  # drop stale and unsolicited values
                try:
                    self._param_values.get_nowait()
                except queue.Empty:
                    break
            send()
            deadline = time.monotonic() + timeout
            while (left := deadline - time.monotonic()) > 0:
                try:
                    msg = self._param_values.get(timeout=left)
                except queue.Empty:
                    break
                if msg.param_id == name:
                    return float(msg.param_value)
        raise SitlTimeoutError(f"no PARAM_VALUE {name} within {timeout} s (not a parameter?)")

    def get_param(self, name: str, *, timeout: float = 3.0) -> float:
        """A parameter's value (PARAM_REQUEST_READ; the firmware does not answer unknown names).

        Raises:
            SitlTimeoutError: no PARAM_VALUE within ``timeout``.
        """
        msg = self.mav.param_request_read_encode(*VEHICLE_IDS, name.encode(), -1)
        return self._param_exchange(name, lambda: self.send(msg), timeout)

    def set_param(
        self,
        name: str,
        value: float,
        *,
        param_type: int = mavlink2.MAV_PARAM_TYPE_REAL32,
        timeout: float = 3.0,
    ) -> float:
        """PARAM_SET; returns the value the firmware echoes. Acts at run time, not from boot.

        Raises:
            SitlTimeoutError: no PARAM_VALUE within ``timeout``.
        """
        msg = self.mav.param_set_encode(*VEHICLE_IDS, name.encode(), float(value), param_type)
        return self._param_exchange(name, lambda: self.send(msg), timeout)

    # -- the thread

    def _wake(self) -> None:
        wake = self._wake_w
        if wake is not None:
            with contextlib.suppress(OSError):
                wake.send(b"w")

    def _every(self, key: str, period: float, send: Callable[[], None]) -> None:
        """Call ``send`` every ``period`` s in the client's thread, the first time at once.

        Replaces an earlier task of the same ``key``.
        """
        with self._tasks_lock:
            self._tasks[key] = _Periodic(period, send, time.monotonic())
        self._wake()

    def _cancel(self, key: str) -> None:
        with self._tasks_lock:
            self._tasks.pop(key, None)

    def _on_start(self) -> None:
        """Hook: called once connected, before the thread starts."""

    def _on_message(self, t: float, msg: Any) -> None:
        """Hook: one received message (in the client's thread), stamped ``t`` = time.time()."""

    def _run(self) -> None:
        try:
            self._loop()
        except BaseException as exc:  # recorded for the test thread to report
            self.error = exc

    def _loop(self) -> None:
        conn = self._conn
        sock: socket.socket = conn.port
        wake = self._wake_r
        assert wake is not None
        while not self._stop.is_set():
            now = time.monotonic()
            with self._tasks_lock:
                tasks = list(self._tasks.values())
            for task in tasks:
                if now >= task.due:
                    task.send()
                    task.due += task.period
                    if task.due < now:  # fell behind (a stall): do not burst
                        task.due = now + task.period
            with self._tasks_lock:
                next_due = min((t.due for t in self._tasks.values()), default=now + 0.05)
            wait = max(0.0, min(next_due - time.monotonic(), 0.05))
            readable, _, _ = select.select([sock, wake], [], [], wait)
            if wake in readable:
                with contextlib.suppress(BlockingIOError):
                    wake.recv(4096)
            if sock not in readable:
                continue
            try:
                data = sock.recv(65536)
            except BlockingIOError:
                continue
            if not data:
                raise SitlError(f"127.0.0.1:{self.port}: connection closed by the firmware")
            t = time.time()
            for msg in conn.mav.parse_buffer(data) or ():
                if msg.get_type() == "BAD_DATA":
                    self.bad_data += 1
                    continue
                self.received += 1
                if msg.get_type() == "COMMAND_ACK" and (
                    msg.target_system in (0, self.source_system)
                    and msg.target_component in (0, self.source_component)
                ):
                    self._acks.put((t, msg))
                elif msg.get_type() == "PARAM_VALUE" and msg.get_srcSystem() == VEHICLE_IDS[0]:
                    self._param_values.put(msg)
                self._on_message(t, msg)


class GcsPilot(MavClient):
    """A topside pilot: a GCS that sends HEARTBEAT at 1 Hz and, when told, MANUAL_CONTROL.

    Args:
        port: the TCP port (one not used by another client).
        source_system: 255, ArduSub's GCS sysid (MAV_GCS_SYSID).
        source_component: 190 (MAV_COMP_ID_MISSIONPLANNER), as QGroundControl / Cockpit.
        manual_control_hz: the MANUAL_CONTROL rate.
        heartbeat_hz: the HEARTBEAT rate.
    """

    def __init__(
        self,
        port: int,
        *,
        source_system: int = 255,
        source_component: int = 190,
        manual_control_hz: float = 25.0,
        heartbeat_hz: float = 1.0,
        connect_timeout: float = 10.0,
    ) -> None:
        super().__init__(
            port,
            source_system=source_system,
            source_component=source_component,
            connect_timeout=connect_timeout,
            name="pilot",
        )
        self.manual_control_hz = manual_control_hz
        self.heartbeat_hz = heartbeat_hz
        self._stick: tuple[int, int, int, int] | None = None
        self._stick_lock = threading.Lock()
        #: Wall-clock time of the first non-neutral MANUAL_CONTROL sent (since the last reset).
        self.first_input_at: float | None = None
        #: Wall-clock time of the last MANUAL_CONTROL sent, and how many were sent.
        self.last_input_at: float | None = None
        self.manual_control_sent = 0

    def _on_start(self) -> None:
        self._every("heartbeat", 1.0 / self.heartbeat_hz, self._heartbeat)
        if self._stick is not None:  # manual_control() before start()
            self._every("manual_control", 1.0 / self.manual_control_hz, self._manual_control)

    def _heartbeat(self) -> None:
        self.send(
            self.mav.heartbeat_encode(
                mavlink2.MAV_TYPE_GCS,
                mavlink2.MAV_AUTOPILOT_INVALID,
                0,
                0,
                mavlink2.MAV_STATE_ACTIVE,
            )
        )

    def _manual_control(self) -> None:
        with self._stick_lock:  # never a frame after stop_manual_control returned
            if self._stick is None:
                return
            x, y, z, r = self._stick
            sent = self.send(self.mav.manual_control_encode(VEHICLE_IDS[0], x, y, z, r, 0))
            self.manual_control_sent += 1
            self.last_input_at = sent
            if self.first_input_at is None and (x, y, z, r) != (0, 0, 500, 0):
                self.first_input_at = sent

    def manual_control(self, x: int = 0, y: int = 0, z: int = 500, r: int = 0) -> None:
        """Send MANUAL_CONTROL (target 1) with these axes at ``manual_control_hz`` from now on.

        x forward, y lateral, r yaw in -1000..1000; z throttle 0..1000 with 500 neutral. The first
        frame goes out at once (in the client's thread).
        """
        for axis, value, low in (("x", x, -1000), ("y", y, -1000), ("z", z, 0), ("r", r, -1000)):
            if not low <= value <= 1000:
                raise ValueError(f"{axis}={value} out of {low}..1000")
        with self._stick_lock:
            self._stick = (x, y, z, r)
        if self._conn is not None:
            self._every("manual_control", 1.0 / self.manual_control_hz, self._manual_control)

    def stop_manual_control(self) -> None:
        """Stop sending MANUAL_CONTROL (the firmware holds the last values RC_OVERRIDE_TIME)."""
        with self._stick_lock:
            self._cancel("manual_control")
            self._stick = None

    def reset_first_input(self) -> None:
        """Forget :attr:`first_input_at` (the next non-neutral frame sets it again)."""
        self.first_input_at = None

    def set_mode(self, name: str, *, timeout: float = 3.0) -> CommandAck:
        """DO_SET_MODE (custom mode ``name``, e.g. ``"ALT_HOLD"``) and its ACK.

        Raises:
            SitlError: the firmware refused the mode.
        """
        number = ARDUSUB_MODES[name.upper()]
        ack = self.command_long(
            mavlink2.MAV_CMD_DO_SET_MODE,
            float(mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED),
            float(number),
            timeout=timeout,
        )
        if not ack.accepted:
            raise SitlError(f"mode {name} refused: MAV_RESULT {ack.result}")
        return ack

    def arm(self, *, timeout: float = 10.0) -> CommandAck:
        """Arm, retrying (bounded by ``timeout``) while the firmware still refuses after boot.

        Right after boot ArduSub answers FAILED ("Battery 1 unhealthy") for about 2 s.

        Raises:
            SitlError: not accepted within ``timeout``.
        """
        deadline = time.monotonic() + timeout
        while True:
            ack = self.command_long(mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 1.0)
            if ack.accepted:
                return ack
            retry = ack.result in (_MAV_RESULT_TEMPORARILY_REJECTED, _MAV_RESULT_FAILED)
            if not retry or time.monotonic() + 0.25 > deadline:
                raise SitlError(f"arm refused: MAV_RESULT {ack.result}")
            time.sleep(0.25)

    def disarm(self, *, timeout: float = 3.0) -> CommandAck:
        """Disarm.

        Raises:
            SitlError: the firmware refused.
        """
        ack = self.command_long(mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 0.0, timeout=timeout)
        if not ack.accepted:
            raise SitlError(f"disarm refused: MAV_RESULT {ack.result}")
        return ack


class Observer(MavClient):
    """Records what the firmware reports on one link: RC_CHANNELS, SERVO_OUTPUT_RAW, HEARTBEAT.

    On start it asks (SET_MESSAGE_INTERVAL, on its own link only) for RC_CHANNELS and
    SERVO_OUTPUT_RAW at ``rate_hz``. It sends no HEARTBEAT, and its default sysid (254) is not the
    GCS's, so it never counts as GCS contact nor as a pilot. The recorded lists only grow; read
    them through the snapshot methods, from any thread.

    Args:
        port: the TCP port (one not used by another client).
        rate_hz: the requested RC_CHANNELS / SERVO_OUTPUT_RAW rate; 0 leaves the defaults (2 Hz).
    """

    def __init__(
        self,
        port: int,
        *,
        rate_hz: float = 50.0,
        source_system: int = 254,
        source_component: int = 190,
        connect_timeout: float = 10.0,
        name: str = "observer",
    ) -> None:
        super().__init__(
            port,
            source_system=source_system,
            source_component=source_component,
            connect_timeout=connect_timeout,
            name=name,
        )
        self.rate_hz = rate_hz
        self._lock = threading.Lock()
        self._rc: list[Sample] = []
        self._servo: list[Sample] = []
        self._heartbeats: list[HeartbeatSample] = []
        self._statustext: list[StatusText] = []
        #: Other systems' HEARTBEATs the firmware forwarded to this link: (t, sysid, compid, type).
        self._foreign: list[tuple[float, int, int, int]] = []

    def start(self) -> Self:
        """Connect, start recording and request the rates (each ACK must be ACCEPTED)."""
        super().start()
        try:
            if self.rate_hz > 0:
                for message_id in (
                    mavlink2.MAVLINK_MSG_ID_RC_CHANNELS,
                    mavlink2.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW,
                ):
                    ack = self.set_message_interval(message_id, self.rate_hz)
                    if not ack.accepted:
                        raise SitlError(f"SET_MESSAGE_INTERVAL {message_id}: {ack.result}")
        except BaseException:
            self.stop()
            raise
        return self

    def _on_message(self, t: float, msg: Any) -> None:
        kind = msg.get_type()
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        if kind == "HEARTBEAT" and src != VEHICLE_IDS:
            with self._lock:
                self._foreign.append((t, src[0], src[1], int(msg.type)))
            return
        if src != VEHICLE_IDS:
            return
        if kind == "RC_CHANNELS":
            values = tuple(int(getattr(msg, f"chan{i}_raw")) for i in range(1, 9))
            with self._lock:
                self._rc.append(Sample(t, values, int(msg.time_boot_ms)))
        elif kind == "SERVO_OUTPUT_RAW":
            values = tuple(int(getattr(msg, f"servo{i}_raw")) for i in range(1, 7))
            with self._lock:
                self._servo.append(Sample(t, values, int(msg.time_usec) // 1000))
        elif kind == "HEARTBEAT":
            armed = bool(msg.base_mode & mavlink2.MAV_MODE_FLAG_SAFETY_ARMED)
            hb = HeartbeatSample(
                t, armed, int(msg.custom_mode), int(msg.base_mode), int(msg.system_status)
            )
            with self._lock:
                self._heartbeats.append(hb)
        elif kind == "STATUSTEXT":
            with self._lock:
                self._statustext.append(StatusText(t, int(msg.severity), str(msg.text)))

    # -- snapshots

    @staticmethod
    def _window(items: Sequence[_S], since: float, until: float) -> list[_S]:
        return [s for s in items if since <= s.t <= until]

    def rc_channels(self, since: float = -math.inf, until: float = math.inf) -> list[Sample]:
        """RC_CHANNELS samples (chan1..8) received in [since, until]."""
        with self._lock:
            return self._window(self._rc, since, until)

    def servo_outputs(self, since: float = -math.inf, until: float = math.inf) -> list[Sample]:
        """SERVO_OUTPUT_RAW samples (servo1..6) received in [since, until]."""
        with self._lock:
            return self._window(self._servo, since, until)

    def heartbeats(
        self, since: float = -math.inf, until: float = math.inf
    ) -> list[HeartbeatSample]:
        """The vehicle's HEARTBEATs received in [since, until]."""
        with self._lock:
            return self._window(self._heartbeats, since, until)

    def statustexts(self, since: float = -math.inf) -> list[StatusText]:
        """STATUSTEXTs received since ``since``."""
        with self._lock:
            return [s for s in self._statustext if s.t >= since]

    def foreign_heartbeats(self, since: float = -math.inf) -> list[tuple[float, int, int, int]]:
        """HEARTBEATs of other systems forwarded to this link: (t, sysid, compid, type)."""
        with self._lock:
            return [h for h in self._foreign if h[0] >= since]

    # -- waits

    def wait_for(
        self, predicate: Callable[[], bool], timeout: float, *, what: str = "condition"
    ) -> float:
        """Poll ``predicate`` (every 10 ms) until it holds; returns the time.time() it did.

        Raises:
            SitlTimeoutError: not within ``timeout`` s.
            SitlError: the observer's link ended.
        """
        deadline = time.monotonic() + timeout
        while True:
            if predicate():
                return time.time()
            if self.error is not None:
                raise SitlError(f"observer stopped: {self.error!r}")
            if time.monotonic() >= deadline:
                raise SitlTimeoutError(f"{what}: not within {timeout} s")
            time.sleep(0.01)

    def _wait_sample(
        self,
        snapshot: Callable[[float], Sequence[_T]],
        predicate: Callable[[_T], bool],
        since: float,
        timeout: float,
        what: str,
    ) -> _T:
        found: list[_T] = []

        def check() -> bool:
            for sample in snapshot(since):
                if predicate(sample):
                    found.append(sample)
                    return True
            return False

        self.wait_for(check, timeout, what=what)
        return found[0]

    def wait_rc(
        self,
        predicate: Callable[[Sample], bool],
        *,
        since: float = -math.inf,
        timeout: float = 5.0,
        what: str = "RC_CHANNELS sample",
    ) -> Sample:
        """The first RC_CHANNELS sample received at or after ``since`` satisfying ``predicate``."""
        return self._wait_sample(self.rc_channels, predicate, since, timeout, what)

    def wait_servo(
        self,
        predicate: Callable[[Sample], bool],
        *,
        since: float = -math.inf,
        timeout: float = 5.0,
        what: str = "SERVO_OUTPUT_RAW sample",
    ) -> Sample:
        """The first SERVO_OUTPUT_RAW sample at or after ``since`` satisfying ``predicate``."""
        return self._wait_sample(self.servo_outputs, predicate, since, timeout, what)

    def wait_heartbeat(
        self,
        predicate: Callable[[HeartbeatSample], bool] = lambda hb: True,
        *,
        since: float = -math.inf,
        timeout: float = 5.0,
        what: str = "HEARTBEAT",
    ) -> HeartbeatSample:
        """The first vehicle HEARTBEAT at or after ``since`` satisfying ``predicate``."""
        return self._wait_sample(self.heartbeats, predicate, since, timeout, what)

    def wait_samples(self, count: int, *, since: float, timeout: float = 5.0) -> list[Sample]:
        """Wait until ``count`` RC_CHANNELS samples arrived since ``since``; returns them."""
        self.wait_for(
            lambda: len(self.rc_channels(since)) >= count,
            timeout,
            what=f"{count} RC_CHANNELS samples",
        )
        return self.rc_channels(since)


class OverrideClient(Observer):
    """Stands in for rovapp's output stage: RC_CHANNELS_OVERRIDE from sysid 255, compid 191.

    Sends a HEARTBEAT (an onboard controller, as rovapp does) at 1 Hz and, after :meth:`hold`,
    RC_CHANNELS_OVERRIDE at ``override_hz`` with the held channels and 65535 (ignore) elsewhere.
    :meth:`release` sends the one frame that hands channels back and stops sending. As an
    :class:`Observer` it also records what rovapp would see on its own link (RC_CHANNELS and
    SERVO_OUTPUT_RAW at ``rate_hz``, HEARTBEATs).
    """

    def __init__(
        self,
        port: int,
        *,
        source_system: int = 255,
        source_component: int = 191,
        override_hz: float = 40.0,
        rate_hz: float = 50.0,
        heartbeat: bool = True,
        connect_timeout: float = 10.0,
    ) -> None:
        super().__init__(
            port,
            rate_hz=rate_hz,
            source_system=source_system,
            source_component=source_component,
            connect_timeout=connect_timeout,
            name="app",
        )
        self.override_hz = override_hz
        self.heartbeat = heartbeat
        self._held: tuple[int, ...] | None = None
        self._held_lock = threading.Lock()
        #: Wall-clock time of the last RC_CHANNELS_OVERRIDE, how many, and of the release frame.
        self.last_sent_at: float | None = None
        self.sent = 0
        self.released_at: float | None = None

    def _on_start(self) -> None:
        if self.heartbeat:
            self._every("heartbeat", 1.0, self._heartbeat)

    def _heartbeat(self) -> None:
        self.send(
            self.mav.heartbeat_encode(
                mavlink2.MAV_TYPE_ONBOARD_CONTROLLER,
                mavlink2.MAV_AUTOPILOT_INVALID,
                0,
                0,
                mavlink2.MAV_STATE_ACTIVE,
            )
        )

    def frame(self, values: Sequence[int]) -> float:
        """Send one RC_CHANNELS_OVERRIDE with 18 ``values`` (padded with 65535); its send time."""
        v = [int(x) for x in values] + [RC_IGNORE] * (18 - len(values))
        if len(v) != 18 or any(not 0 <= x <= RC_IGNORE for x in v):
            raise ValueError(f"need up to 18 values in 0..65535, got {values}")
        sent = self.send(self.mav.rc_channels_override_encode(VEHICLE_IDS[0], VEHICLE_IDS[1], *v))
        self.last_sent_at = sent
        self.sent += 1
        return sent

    def _repeat(self) -> None:
        with self._held_lock:  # never a held frame after the release frame
            if self._held is not None:
                self.frame(self._held)

    def hold(self, channels: Mapping[int, int]) -> None:
        """Override ``channels`` (1-based number -> µs) at ``override_hz`` from now on."""
        values = [RC_IGNORE] * 18
        for number, value in channels.items():
            values[number - 1] = value
        with self._held_lock:
            self._held = tuple(values)
        self._every("override", 1.0 / self.override_hz, self._repeat)

    def stop_sending(self) -> None:
        """Stop the repeated frames without a release frame (ArduSub holds the last one 3 s)."""
        with self._held_lock:
            self._cancel("override")
            self._held = None

    def release(
        self, channels: Sequence[int] = ROVAPP_CHANNELS, *, value: int = RC_RELEASE
    ) -> float:
        """Stop sending, then send one frame with ``value`` on ``channels`` (65535 elsewhere).

        ``value`` 0 releases channels 1-8 (MAVLink's rule; see :data:`RC_RELEASE` for what
        ArduSub makes of it); 1500 is a neutral frame instead, neutral at once either way. No held
        frame follows the release frame. Returns the frame's send time.
        """
        values = [RC_IGNORE] * 18
        for number in channels:
            values[number - 1] = value
        with self._held_lock:
            self._cancel("override")
            self._held = None
            self.released_at = self.frame(values)
        return self.released_at
