"""Sans-I/O MAVLink session: bytes in, decoded messages and link state out; messages to bytes.

This is the one box pymavlink lives in (with :mod:`rovapp.vehicle.link`, which only moves the
bytes). It uses pymavlink's generated codec directly, ``MAVLink(file=None)`` with
``parse_buffer`` and ``msg.pack``: no ``mavutil``, no threads, no ``os.environ`` or dialect
switching. Nothing here does I/O or reads a clock; times are passed in, so the contract
transcripts can be replayed through it at their recorded times.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from rovapp.safety.signing import (
    ARDUPILOT_UNSIGNED_OK,
    SigningCounters,
    VerifyingMAVLink,
    make_signing,
)

__all__ = [
    "ARDUSUB_MODES",
    "MAV_RESULT_NAMES",
    "AutopilotState",
    "MavlinkSession",
    "SkippedFrame",
    "frame_message_id",
    "message_id",
    "mode_name",
    "mode_number",
    "numeric_fields",
]

#: ArduSub's mode numbers (``ArduSub/mode.h``); pymavlink's own map lacks 20 and 21.
ARDUSUB_MODES: dict[str, int] = {
    "STABILIZE": 0,
    "ACRO": 1,
    "ALT_HOLD": 2,
    "AUTO": 3,
    "GUIDED": 4,
    "CIRCLE": 7,
    "SURFACE": 9,
    "POSHOLD": 16,
    "MANUAL": 19,
    "MOTOR_DETECT": 20,
    "SURFTRAK": 21,
}
_MODE_NAMES = {number: name for name, number in ARDUSUB_MODES.items()}

#: MAV_RESULT names, for messages (the contract records 0, 2, 3 and 4 from ArduSub).
MAV_RESULT_NAMES: dict[int, str] = {
    0: "ACCEPTED",
    1: "TEMPORARILY_REJECTED",
    2: "DENIED",
    3: "UNSUPPORTED",
    4: "FAILED",
    5: "IN_PROGRESS",
    6: "CANCELLED",
}

_ARMED_FLAG = mavlink.MAV_MODE_FLAG_SAFETY_ARMED  # 0x80 of HEARTBEAT.base_mode
_UINT16_MAX = 65535


def mode_name(custom_mode: int) -> str:
    """ArduSub mode name of ``custom_mode`` (``"MODE_<n>"`` when unknown)."""
    return _MODE_NAMES.get(custom_mode, f"MODE_{custom_mode}")


def mode_number(name: str) -> int:
    """ArduSub mode number of ``name`` (case-insensitive).

    Raises:
        ValueError: not an ArduSub mode.
    """
    try:
        return ARDUSUB_MODES[name.upper()]
    except KeyError:
        known = ", ".join(ARDUSUB_MODES)
        raise ValueError(f"unknown ArduSub mode {name!r} (known: {known})") from None


def message_id(name: str) -> int:
    """MAVLink message id of ``name`` in the ardupilotmega dialect.

    Raises:
        ValueError: no such message.
    """
    cls = getattr(mavlink, f"MAVLink_{name.lower()}_message", None)
    if cls is None:
        raise ValueError(f"unknown MAVLink message {name!r}")
    return int(cls.id)


def frame_message_id(frame: bytes | bytearray) -> int | None:
    """The message id in the header of a MAVLink 1 or 2 frame (``None``: too short or no magic)."""
    if len(frame) >= 10 and frame[0] == 0xFD:
        return frame[7] | frame[8] << 8 | frame[9] << 16
    if len(frame) >= 6 and frame[0] == 0xFE:
        return frame[5]
    return None


class SkippedFrame:
    """A well-framed message whose id the session was not asked to decode (see ``decode``)."""

    __slots__ = ("msg_id",)

    def __init__(self, msg_id: int) -> None:
        self.msg_id = msg_id

    def get_type(self) -> str:
        """``"SKIPPED"``, as pymavlink names its own placeholder ``"BAD_DATA"``."""
        return "SKIPPED"


def _decode_only(parser: Any, wanted: frozenset[int]) -> None:
    """Make ``parser`` skip the payload decode, CRC and signature check of unwanted ids.

    pymavlink calls ``self.decode(frame)`` once per complete frame, after its own framing and
    resynchronisation; an instance attribute shadows the method for this parser only, for the
    plain codec and for :class:`VerifyingMAVLink` alike. A skipped frame is never acted on, so
    neither its CRC nor its signature matters (and a signed link's state is not touched).
    """
    decode: Callable[[bytearray], Any] = parser.decode

    def filtered(frame: bytearray) -> Any:
        # pymavlink only hands over whole frames (header + CRC at least): the id is there.
        msg_id = frame_message_id(frame)
        if msg_id is None or msg_id in wanted:
            return decode(frame)
        return SkippedFrame(msg_id)

    parser.decode = filtered


def numeric_fields(msg: Any) -> dict[str, float]:
    """The numeric fields of a decoded message; array items as ``name[i]``, strings left out.

    BATTERY_STATUS.voltages becomes ``voltages[0]`` .. ``voltages[9]`` (mV; UINT16_MAX for a
    cell not reported), so a plugin reads the pack's voltage without pymavlink.
    """
    out: dict[str, float] = {}
    for name in msg.get_fieldnames():
        value = getattr(msg, name)
        if isinstance(value, int | float):  # bool is an int
            out[name] = float(value)
        elif isinstance(value, list | tuple):
            for i, item in enumerate(value):
                if isinstance(item, int | float):
                    out[f"{name}[{i}]"] = float(item)
    return out


@dataclass(frozen=True, slots=True)
class AutopilotState:
    """What the last autopilot HEARTBEAT said, and when it came."""

    stamp: float
    armed: bool
    custom_mode: int
    base_mode: int
    system_status: int

    @property
    def mode(self) -> str:
        """ArduSub mode name."""
        return mode_name(self.custom_mode)


class MavlinkSession:
    """MAVLink codec and link state of one connection to one autopilot.

    Args:
        source_system: our sysid; ArduSub drops RC override from anything but its GCS id.
        source_component: our component id.
        target_system: the autopilot's sysid.
        target_component: the autopilot's component id.
        heartbeat_timeout_s: autopilot HEARTBEAT silence after which :meth:`link_up` is False.
        silence_timeout_s: optionally also False after this long without *any* autopilot
            message (ArduSub streams ATTITUDE at 10 Hz, so a dead downlink shows in a few
            hundred ms instead of three missed 1 Hz heartbeats).
        decode: the message names to decode (``None``: all). Frames of other ids are framed
            and counted in :attr:`skipped` but not decoded: ArduSub streams ~100 messages a
            second, most of which nothing on board reads. HEARTBEAT is always decoded.

    Raises:
        ValueError: an unknown message name in ``decode``.
    """

    def __init__(
        self,
        *,
        source_system: int = 255,
        source_component: int = 191,
        target_system: int = 1,
        target_component: int = 1,
        heartbeat_timeout_s: float = 3.0,
        silence_timeout_s: float | None = None,
        decode: Iterable[str] | None = None,
    ) -> None:
        self.source_system = source_system
        self.source_component = source_component
        self.target_system = target_system
        self.target_component = target_component
        self.heartbeat_timeout_s = heartbeat_timeout_s
        self.silence_timeout_s = silence_timeout_s
        self.last_rx: float | None = None
        self._tx = mavlink.MAVLink(None, srcSystem=source_system, srcComponent=source_component)
        self._rx = mavlink.MAVLink(None, srcSystem=source_system, srcComponent=source_component)
        # Without robust parsing pymavlink raises on the first non-MAVLink byte, and ArduSub's
        # TCP console starts with ~170 bytes of plain text (contract, "Link and identity").
        self._rx.robust_parsing = True
        self._decode: frozenset[int] | None = (
            None if decode is None else frozenset({0, *(message_id(n) for n in decode)})
        )
        if self._decode is not None:
            _decode_only(self._rx, self._decode)
        self.autopilot: AutopilotState | None = None
        self.bad_frames = 0
        self.received = 0
        self.foreign = 0  # frames from other systems/components (a GCS, BlueOS services)
        self.skipped = 0  # frames of ids not in ``decode``, from anyone
        #: Signature outcomes once signing is enabled (``None``: unsigned session).
        self.signing: SigningCounters | None = None
        #: When the first frame failed the signature check (``None``: none did).
        self.first_rejected_at: float | None = None

    # -- signing --------------------------------------------------------------------------------
    def enable_signing(
        self, key: bytes, *, link_id: int, timestamp: int, accept_unsigned: bool = False
    ) -> None:
        """Sign every frame we send and reject unsigned or badly signed frames we receive.

        Sending and receiving share one signing state, so the timestamp we sign with follows
        the newest one accepted, as the MAVLink C library does. A rejected frame comes back
        from pymavlink as ``BAD_DATA``: it is counted in :attr:`bad_frames` (and by reason in
        :attr:`signing`) and never reaches the link state. Unsigned RADIO_STATUS/RADIO are
        accepted as ArduPilot does (they are counted in :attr:`foreign`: not from the autopilot).

        Args:
            key: the 32-byte secret shared with the autopilot.
            link_id: our link id in the signature.
            timestamp: the starting signing timestamp (10 µs units since 2015-01-01 UTC).
            accept_unsigned: also accept unsigned frames (while the autopilot is migrated).

        Raises:
            ValueError: the key is not 32 bytes.
        """
        state = make_signing(key, link_id=link_id, timestamp=timestamp, sign_outgoing=True)
        self.signing = SigningCounters()
        self._tx.signing = state
        self._rx = VerifyingMAVLink(
            self.source_system,
            self.source_component,
            signing=state,
            counters=self.signing,
            accept_unsigned=None if accept_unsigned else ARDUPILOT_UNSIGNED_OK,
        )
        if self._decode is not None:
            _decode_only(self._rx, self._decode)

    @property
    def signs(self) -> bool:
        """True once :meth:`enable_signing` was called."""
        return self.signing is not None

    @property
    def signed_frames_seen(self) -> int:
        """Signed frames received (checked or not): the autopilot signs if this grows."""
        return int(self._rx.signing.sig_count)

    # -- receiving ------------------------------------------------------------------------------
    def receive(self, data: bytes, now: float) -> list[Any]:
        """Decode ``data`` and update the autopilot state.

        Returns:
            The decoded messages that came from the autopilot (sysid/compid as configured);
            undecodable bytes are counted in :attr:`bad_frames`, others' frames in
            :attr:`foreign`, frames not asked for (``decode``) in :attr:`skipped`.
        """
        messages = self._rx.parse_buffer(data) or []
        out = []
        for msg in messages:
            kind = msg.get_type()
            if kind == "SKIPPED":
                self.skipped += 1
                continue
            if kind == "BAD_DATA":
                self.bad_frames += 1
                if self.first_rejected_at is None and self.signing and self.signing.rejected:
                    self.first_rejected_at = now
                continue
            self.received += 1
            if (
                msg.get_srcSystem() != self.target_system
                or msg.get_srcComponent() != self.target_component
            ):
                self.foreign += 1
                continue
            self.last_rx = now
            if kind == "HEARTBEAT" and msg.type == mavlink.MAV_TYPE_SUBMARINE:
                self.autopilot = AutopilotState(
                    now,
                    bool(msg.base_mode & _ARMED_FLAG),
                    int(msg.custom_mode),
                    int(msg.base_mode),
                    int(msg.system_status),
                )
            out.append(msg)
        return out

    def link_up(self, now: float) -> bool:
        """True while the autopilot's last HEARTBEAT (and message) is younger than the timeouts."""
        state = self.autopilot
        if state is None or now - state.stamp > self.heartbeat_timeout_s:
            return False
        silence = self.silence_timeout_s
        return silence is None or (self.last_rx is not None and now - self.last_rx <= silence)

    def is_ack_for_us(self, msg: Any) -> bool:
        """True for a COMMAND_ACK addressed to us (ArduSub echoes our sysid and compid)."""
        if msg.get_type() != "COMMAND_ACK":
            return False
        system = getattr(msg, "target_system", 0)
        component = getattr(msg, "target_component", 0)
        # MAVLink 1 ACKs carry no target: zero means "everyone", so accept it.
        return system in (0, self.source_system) and component in (0, self.source_component)

    # -- sending --------------------------------------------------------------------------------
    def _pack(self, msg: Any) -> bytes:
        # pymavlink advances the sequence number only in MAVLink.send(), which we do not use
        # (the transport sends): without this every frame went out as seq 0, and whoever
        # watches the link for loss (pymavlink's mavutil packet_loss(), MAVProxy, QGC, all
        # fed by mavlink-router on BlueOS) counts 255 lost packets per frame.
        frame = bytes(msg.pack(self._tx))
        self._tx.seq = (self._tx.seq + 1) % 256
        return frame

    def heartbeat(self) -> bytes:
        """Our HEARTBEAT: an onboard computer, not an autopilot."""
        return self._pack(
            self._tx.heartbeat_encode(
                mavlink.MAV_TYPE_ONBOARD_CONTROLLER,
                mavlink.MAV_AUTOPILOT_INVALID,
                0,
                0,
                mavlink.MAV_STATE_ACTIVE,
                3,
            )
        )

    def rc_override(self, channels: Sequence[int]) -> bytes:
        """RC_CHANNELS_OVERRIDE for 8-18 channel values (65535 = leave the channel alone).

        Raises:
            ValueError: fewer than 8 or more than 18 values, or a value out of 0..65535.
        """
        if not 8 <= len(channels) <= 18:
            raise ValueError(f"need 8..18 channel values, got {len(channels)}")
        values = [int(v) for v in channels] + [_UINT16_MAX] * (18 - len(channels))
        if any(not 0 <= v <= _UINT16_MAX for v in values):
            raise ValueError(f"channel values must be 0..65535, got {values}")
        msg = self._tx.rc_channels_override_encode(
            self.target_system, self.target_component, *values
        )
        return self._pack(msg)

    def command_long(
        self, command: int, params: Sequence[float] = (), confirmation: int = 0
    ) -> bytes:
        """COMMAND_LONG to the autopilot with up to seven parameters (the rest 0)."""
        if len(params) > 7:
            raise ValueError(f"COMMAND_LONG takes 7 parameters, got {len(params)}")
        p = [float(x) for x in params] + [0.0] * (7 - len(params))
        if any(math.isnan(x) for x in p):
            raise ValueError("COMMAND_LONG parameters must not be NaN")
        msg = self._tx.command_long_encode(
            self.target_system, self.target_component, command, confirmation, *p
        )
        return self._pack(msg)

    def arm_disarm(self, arm: bool, *, force: bool = False, confirmation: int = 0) -> bytes:
        """MAV_CMD_COMPONENT_ARM_DISARM (param2 = 21196 forces)."""
        return self.command_long(
            mavlink.MAV_CMD_COMPONENT_ARM_DISARM,
            (1.0 if arm else 0.0, 21196.0 if force else 0.0),
            confirmation,
        )

    def set_mode(self, custom_mode: int, confirmation: int = 0) -> bytes:
        """MAV_CMD_DO_SET_MODE with the custom-mode flag (param1 = 0 is DENIED by ArduSub)."""
        return self.command_long(
            mavlink.MAV_CMD_DO_SET_MODE,
            (float(mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED), float(custom_mode)),
            confirmation,
        )

    def set_message_interval(self, msg_id: int, rate_hz: float, confirmation: int = 0) -> bytes:
        """MAV_CMD_SET_MESSAGE_INTERVAL (never REQUEST_DATA_STREAM: it cancels these)."""
        interval_us = round(1e6 / rate_hz)
        return self.command_long(
            mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, (float(msg_id), float(interval_us)), confirmation
        )

    def motor_test(self, motor: int, pwm: int, timeout_s: float = 1.0) -> bytes:
        """MAV_CMD_DO_MOTOR_TEST: one motor at a PWM, in board order (see docs/vehicle-link.md)."""
        return self.command_long(
            mavlink.MAV_CMD_DO_MOTOR_TEST,
            (
                float(motor),
                float(mavlink.MOTOR_TEST_THROTTLE_PWM),
                float(pwm),
                float(timeout_s),
                0.0,
                float(mavlink.MOTOR_TEST_ORDER_BOARD),
            ),
        )

    def param_request_read(self, name: str) -> bytes:
        """PARAM_REQUEST_READ of parameter ``name`` (by name: index -1).

        Raises:
            ValueError: the name is empty, longer than 16 characters or not ASCII.
        """
        if not name or len(name) > 16 or not name.isascii():
            raise ValueError(f"parameter names are 1..16 ASCII characters, got {name!r}")
        msg = self._tx.param_request_read_encode(
            self.target_system, self.target_component, name.encode("ascii"), -1
        )
        return self._pack(msg)

    def manual_control(self, x: int, y: int, z: int, r: int) -> bytes:
        """MANUAL_CONTROL to the autopilot (ArduSub: z 0..1000 with 500 neutral)."""
        msg = self._tx.manual_control_encode(self.target_system, x, y, z, r, 0)
        return self._pack(msg)

    # -- state readout --------------------------------------------------------------------------
    def __repr__(self) -> str:
        state = self.autopilot
        desc = "no heartbeat" if state is None else f"{state.mode} armed={state.armed}"
        return (
            f"<MavlinkSession {self.source_system}/{self.source_component} -> "
            f"{self.target_system}/{self.target_component} [{desc}] rx={self.received} "
            f"bad={self.bad_frames}>"
        )
