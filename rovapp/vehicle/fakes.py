"""Shipped fakes for the vehicle link, fed bytes like the real thing.

* :class:`FakeArduSub`: a small sans-I/O ArduSub that answers the way the real firmware did in
  ``ardusub-contract.md`` — 1 Hz HEARTBEAT from 1/1 (type SUBMARINE, base_mode 81/209), the
  recorded COMMAND_ACK results, the GCS-sysid gate on RC override, the 3 s override timeout,
  the GCS failsafe, the vectored mixer on SERVO_OUTPUT_RAW — and records every override it
  accepted, so tests assert on what the "vehicle" received. It is not the simulator (that is
  ``rovapp.sim.autopilot``); it only exists so the link can be tested on its own.
* :func:`encode_recorded`: re-encodes one message of the contract transcripts to wire bytes.
* :class:`CuttableTransport`: wraps any transport; either direction can be cut (a tether
  fault, a dead autopilot) while the other keeps working.
"""

from __future__ import annotations

import asyncio
import contextlib
import math
from dataclasses import dataclass, field
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from rovapp.clock import Clock
from rovapp.vehicle.session import ARDUSUB_MODES
from rovapp.vehicle.transports import Transport

__all__ = [
    "ARDUSUB_CONSOLE_BANNER",
    "CuttableTransport",
    "FakeArduSub",
    "OverrideRecord",
    "encode_recorded",
]

#: The plain text ArduSub SITL writes on its TCP console before the first MAVLink frame.
ARDUSUB_CONSOLE_BANNER = (
    b"\n\nInit ArduSub V4.7.0-dev (90700977)\n\nFree RAM: 524288\nBooting 0/0\n"
    b"Firmware change: erasing EEPROM...\ndone.\n0 0 0 AP_Logger_File: buffer size=204800\n"
)

# Vectored-frame factors of (forward ch5, lateral ch6, yaw ch4, throttle ch3) per servo 1..6,
# exactly as measured in the contract's mixing table (±100 µs in -> ±100 µs out).
_MIXER = (
    (-1, +1, +1, 0),
    (-1, -1, -1, 0),
    (+1, +1, -1, 0),
    (+1, -1, +1, 0),
    (0, 0, 0, -1),
    (0, 0, 0, -1),
)
_RESULT_ACCEPTED, _RESULT_DENIED, _RESULT_UNSUPPORTED, _RESULT_FAILED = 0, 2, 3, 4


def encode_recorded(kind: str, fields: dict[str, Any], src: tuple[int, int]) -> bytes:
    """Wire bytes (MAVLink 2) of a recorded message: ``None`` fields (NaN in JSON) become NaN."""
    mav = mavlink.MAVLink(None, srcSystem=src[0], srcComponent=src[1])
    cls = getattr(mavlink, f"MAVLink_{kind.lower()}_message")
    args = []
    for name in cls.fieldnames:
        value = fields.get(name, 0)
        if value is None:
            value = math.nan
        elif isinstance(value, list):
            value = [math.nan if v is None else v for v in value]
        elif isinstance(value, str):
            value = value.encode()
        args.append(value)
    return bytes(cls(*args).pack(mav))


@dataclass(frozen=True, slots=True)
class OverrideRecord:
    """One RC override the fake accepted: when, from whom, channels 1-8 after applying it."""

    stamp: float
    source: tuple[int, int]
    channels: tuple[int, ...]


@dataclass
class FakeArduSub:
    """Sans-I/O ArduSub stand-in (see the module docstring).

    Attributes:
        boot_refuse_arm_s: arming is refused with 4 FAILED until this time (the contract's
            "Arm: Battery 1 unhealthy" for ~2.2 s after boot).
        rc_override_time: ``RC_OVERRIDE_TIME``, s.
        fs_gcs_timeout: ``FS_GCS_TIMEOUT`` (action: disarm), s.
        silent: when True nothing the fake sends gets out (the vehicle-to-app direction is
            dead); what it receives is still handled and recorded.
    """

    sysid: int = 1
    compid: int = 1
    gcs_sysid: int = 255
    boot_refuse_arm_s: float = 0.0
    rc_override_time: float = 3.0
    fs_gcs_timeout: float = 5.0
    silent: bool = False
    armed: bool = False
    custom_mode: int = 19
    rc: list[int] = field(default_factory=lambda: [1500] * 8)
    overrides: list[OverrideRecord] = field(default_factory=list)
    ignored_overrides: int = 0
    commands: list[tuple[float, int, tuple[float, ...]]] = field(default_factory=list)
    arm_changes: list[tuple[float, bool]] = field(default_factory=list)
    motor_tests: list[tuple[float, int, int]] = field(default_factory=list)

    def __post_init__(self) -> None:
        self._tx = mavlink.MAVLink(None, srcSystem=self.sysid, srcComponent=self.compid)
        self._rx = mavlink.MAVLink(None, srcSystem=self.sysid, srcComponent=self.compid)
        self._rx.robust_parsing = True
        self._next_heartbeat = 0.0
        self._last_override: float | None = None
        self._last_gcs: float | None = None

    # -- derived state -----------------------------------------------------------------------
    def servos(self) -> list[int]:
        """SERVO_OUTPUT_RAW servo1..6 from the current RC inputs (1500 each when disarmed)."""
        if not self.armed:
            return [1500] * 6
        fwd, lat, yaw, thr = (
            self.rc[4] - 1500,
            self.rc[5] - 1500,
            self.rc[3] - 1500,
            self.rc[2] - 1500,
        )
        out = []
        for f, la, y, t in _MIXER:
            out.append(max(1100, min(1900, 1500 + f * fwd + la * lat + y * yaw + t * thr)))
        return out

    def base_mode(self) -> int:
        """81 disarmed, 209 armed (the contract's MANUAL values)."""
        return 209 if self.armed else 81

    # -- wire ------------------------------------------------------------------------------------
    def _pack(self, msg: Any) -> bytes:
        return bytes(msg.pack(self._tx))

    def _heartbeat(self) -> bytes:
        return self._pack(
            self._tx.heartbeat_encode(
                mavlink.MAV_TYPE_SUBMARINE,
                mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA,
                self.base_mode(),
                self.custom_mode,
                4 if self.armed else 3,
                3,
            )
        )

    def _ack(self, command: int, result: int, target: tuple[int, int]) -> bytes:
        return self._pack(self._tx.command_ack_encode(command, result, 0, 0, target[0], target[1]))

    def _text(self, severity: int, text: str) -> bytes:
        return self._pack(self._tx.statustext_encode(severity, text.encode()))

    def _set_armed(self, armed: bool, now: float) -> list[bytes]:
        if armed == self.armed:
            return []
        self.armed = armed
        self.arm_changes.append((now, armed))
        return [self._text(6, "Arming motors" if armed else "Disarming motors")]

    def tick(self, now: float) -> list[bytes]:
        """Time-driven behaviour: heartbeat, override timeout, GCS failsafe."""
        out: list[bytes] = []
        if self._last_override is not None and now - self._last_override > self.rc_override_time:
            self.rc = [1500] * 8
            self._last_override = None
        if self.armed and self._last_gcs is not None and now - self._last_gcs > self.fs_gcs_timeout:
            out.append(self._text(4, f"MYGCS: {self.gcs_sysid}, heartbeat lost"))
            out += self._set_armed(False, now)
        if now >= self._next_heartbeat:
            self._next_heartbeat = now + 1.0
            out.append(self._heartbeat())
        return [] if self.silent else out

    def receive(self, data: bytes, now: float) -> list[bytes]:
        """Handle bytes from a client; returns the replies."""
        out: list[bytes] = []
        for msg in self._rx.parse_buffer(data) or []:
            kind = msg.get_type()
            if kind == "BAD_DATA":
                continue
            src = (msg.get_srcSystem(), msg.get_srcComponent())
            if src[0] == self.gcs_sysid:
                self._last_gcs = now
            if kind == "RC_CHANNELS_OVERRIDE":
                self._override(msg, src, now)
            elif kind == "COMMAND_LONG" and msg.target_system == self.sysid:
                out += self._command(msg, src, now)
        return [] if self.silent else out

    def _override(self, msg: Any, src: tuple[int, int], now: float) -> None:
        if src[0] != self.gcs_sysid or msg.target_system != self.sysid:
            self.ignored_overrides += 1  # ArduSub drops these silently (contract: sysid 200)
            return
        for i in range(8):
            value = getattr(msg, f"chan{i + 1}_raw")
            if value == 0:
                self.rc[i] = 1500  # released back to the (centred) RC receiver
            elif value != 65535:
                self.rc[i] = int(value)
        self._last_override = now
        self.overrides.append(OverrideRecord(now, src, tuple(self.rc)))

    def _command(self, msg: Any, src: tuple[int, int], now: float) -> list[bytes]:
        cmd = int(msg.command)
        params = tuple(float(getattr(msg, f"param{i}")) for i in range(1, 8))
        self.commands.append((now, cmd, params))
        if cmd == mavlink.MAV_CMD_COMPONENT_ARM_DISARM:
            if params[0] == 1.0 and now < self.boot_refuse_arm_s:
                return [
                    self._text(2, "Arm: Battery 1 unhealthy"),
                    self._ack(cmd, _RESULT_FAILED, src),
                ]
            texts = self._set_armed(params[0] == 1.0, now)
            return [self._ack(cmd, _RESULT_ACCEPTED, src), *texts]
        if cmd == mavlink.MAV_CMD_DO_SET_MODE:
            mode = int(params[1])
            if params[0] != 1.0:
                return [self._ack(cmd, _RESULT_DENIED, src)]
            if mode not in ARDUSUB_MODES.values():
                return [self._ack(cmd, _RESULT_FAILED, src), self._text(4, f"No such mode {mode}")]
            if mode == ARDUSUB_MODES["AUTO"]:
                return [
                    self._ack(cmd, _RESULT_FAILED, src),
                    self._text(4, "Flight mode change failed AUTO"),
                ]
            self.custom_mode = mode
            return [self._ack(cmd, _RESULT_ACCEPTED, src)]
        if cmd == mavlink.MAV_CMD_DO_MOTOR_TEST:
            # As read from ArduSub/motors.cpp (not in the contract): armed only, PWM type only.
            if not self.armed or int(params[1]) != mavlink.MOTOR_TEST_THROTTLE_PWM:
                return [self._ack(cmd, _RESULT_FAILED, src)]
            self.motor_tests.append((now, int(params[0]), int(params[2])))
            return [self._ack(cmd, _RESULT_ACCEPTED, src)]
        if cmd in (mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink.MAV_CMD_REQUEST_MESSAGE):
            return [self._ack(cmd, _RESULT_ACCEPTED, src)]
        return [self._ack(cmd, _RESULT_UNSUPPORTED, src)]

    async def serve(self, transport: Transport, clock: Clock, tick_s: float = 0.05) -> None:
        """Run against ``transport`` on ``clock`` until cancelled or the transport closes."""

        async def ticker() -> None:
            while True:
                for frame in self.tick(clock.now()):
                    await transport.send(frame)
                await clock.sleep(tick_s)

        tick_task = asyncio.create_task(ticker(), name="fake-ardusub.tick")
        try:
            while True:
                try:
                    data = await transport.recv()
                except ConnectionError:
                    return
                for frame in self.receive(data, clock.now()):
                    await transport.send(frame)
        finally:
            tick_task.cancel()
            with contextlib.suppress(asyncio.CancelledError, ConnectionError):
                await tick_task


class CuttableTransport:
    """A transport whose directions can be cut at will; cut traffic is counted and dropped.

    Args:
        inner: the transport to wrap (e.g. the simulator's memory end).
    """

    def __init__(self, inner: Transport) -> None:
        self.inner = inner
        self.cut_receive = False
        self.cut_send = False
        self.dropped_received = 0
        self.dropped_sent = 0

    async def send(self, data: bytes) -> None:
        """Send unless the sending direction is cut."""
        if self.cut_send:
            self.dropped_sent += 1
            return
        await self.inner.send(data)

    async def recv(self) -> bytes:
        """Next datagram from a live receiving direction (cut ones are swallowed)."""
        while True:
            data = await self.inner.recv()
            if not self.cut_receive:
                return data
            self.dropped_received += 1
