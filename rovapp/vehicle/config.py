"""The ``[vehicle]`` section: the autopilot link, the output stage and the direct-thruster mode.

Defaults follow what the real ArduSub firmware does on the wire (``ardusub-contract.md``): the
vehicle is sysid 1 / compid 1, only the GCS sysid (``MAV_GCS_SYSID``, default 255) may send RC
overrides, ACKs come back within 10 ms, overrides expire after ``RC_OVERRIDE_TIME`` = 3 s.
"""

from __future__ import annotations

import ipaddress
from typing import Literal

from pydantic import Field, ValidationInfo, field_validator, model_validator

from rovapp.models import StrictModel
from rovapp.vehicle.transports import parse_peer

__all__ = [
    "DEFAULT_STREAMS",
    "DirectThrusterConfig",
    "DofOutputConfig",
    "OutputConfig",
    "VehicleConfig",
]

#: Stream rates requested with MAV_CMD_SET_MESSAGE_INTERVAL (message name -> Hz). ATTITUDE and
#: VFR_HUD already default to 10 Hz on ArduSub; SCALED_PRESSURE2 (the Bar30) only to 2 Hz.
DEFAULT_STREAMS: dict[str, float] = {
    "ATTITUDE": 10.0,
    "VFR_HUD": 10.0,
    "SCALED_PRESSURE": 5.0,
    "SCALED_PRESSURE2": 10.0,
    "SYS_STATUS": 1.0,
    "SERVO_OUTPUT_RAW": 5.0,
}


def _check_message_name(name: str) -> None:
    # The link resolves every name to an id (streams to request, telemetry to decode); a typo
    # must fail here, with the file and key, not as a traceback when the link is built.
    from rovapp.vehicle.session import message_id  # noqa: PLC0415 - pymavlink: only when set

    try:
        message_id(name)
    except ValueError:
        msg = f"{name!r} is not a MAVLink message (ardupilotmega dialect names: e.g. VFR_HUD)"
        raise ValueError(msg) from None


class DofOutputConfig(StrictModel):
    """How one degree of freedom becomes one RC channel.

    ``pwm = 1500 + clamp(gain * command, -1, 1) * span_us`` (sign flipped when ``reversed``),
    then clamped to ``[OutputConfig.pwm_min, OutputConfig.pwm_max]``.
    """

    channel: int = Field(
        ge=1, le=8, description="RC input channel (ArduSub: 5 fwd, 6 lat, 3 thr, 4 yaw)"
    )
    gain: float = Field(1.0, ge=0.0, le=4.0, description="scale applied to the [-1, 1] command")
    span_us: int = Field(400, ge=0, le=400, description="µs from 1500 at a command of ±1")
    reversed: bool = Field(False, description="flip the sign (vehicle mounted differently)")


class OutputConfig(StrictModel):
    """The RC_CHANNELS_OVERRIDE sender (each new command, plus a keep-alive) and its watchdog."""

    rate_hz: float = Field(
        20.0,
        ge=2.0,
        le=50.0,
        description="minimum override rate (keep-alive); new commands are sent at once",
    )
    watchdog_s: float = Field(
        0.3, gt=0.0, le=2.0, description="a FusedCommand older than this is replaced by neutral"
    )
    pwm_min: int = Field(1100, ge=1000, le=1500, description="lowest PWM ever sent (MOT_PWM_MIN)")
    pwm_max: int = Field(1900, ge=1500, le=2000, description="highest PWM ever sent (MOT_PWM_MAX)")
    surge: DofOutputConfig = DofOutputConfig(channel=5)
    sway: DofOutputConfig = DofOutputConfig(channel=6)
    heave: DofOutputConfig = DofOutputConfig(channel=3)
    yaw: DofOutputConfig = DofOutputConfig(channel=4)
    stop_neutral_frames: int = Field(
        3, ge=1, le=20, description="neutral frames sent on stop before disarming"
    )
    disarm_on_stop: bool = Field(True, description="disarm after the neutral frames on stop")

    @model_validator(mode="after")
    def _distinct_channels(self) -> OutputConfig:
        channels = [self.surge.channel, self.sway.channel, self.heave.channel, self.yaw.channel]
        if len(set(channels)) != len(channels):
            msg = f"each degree of freedom needs its own channel, got {channels}"
            raise ValueError(msg)
        return self


class DirectThrusterConfig(StrictModel):
    """Our own thrust allocation, commanded per motor with MAV_CMD_DO_MOTOR_TEST (dangerous)."""

    battery_voltage: float = Field(
        16.0, description="T200 chart to invert: 10, 12, 14, 16, 18 or 20 V"
    )
    max_thrust_fraction: float = Field(
        0.5, gt=0.0, le=1.0, description="limit of each thruster, fraction of its chart maximum"
    )
    motor_index_base: Literal[0, 1] = Field(
        1, description="index of motor 1 in DO_MOTOR_TEST param1 (unverified on ArduSub)"
    )

    @model_validator(mode="after")
    def _chart_voltage(self) -> DirectThrusterConfig:
        if self.battery_voltage not in (10.0, 12.0, 14.0, 16.0, 18.0, 20.0):
            msg = (
                f"battery_voltage = {self.battery_voltage}: the T200 chart has 10-20 V in 2 V steps"
            )
            raise ValueError(msg)
        return self


class VehicleConfig(StrictModel):
    """The autopilot link (``[vehicle]``)."""

    backend: Literal["pymavlink", "mavsdk"] = Field(
        "pymavlink",
        description="the library that moves the messages: pymavlink, or mavsdk (MAVSDK 4's"
        " MavlinkDirect; no signing, no udpin)",
    )
    connection: str = Field(
        "udpin:127.0.0.1:14550",
        pattern=r"^(udpin|udpout|tcp|serial|memory):.+$",
        description="udpin:HOST:PORT, udpout:HOST:PORT, tcp:HOST:PORT or serial:DEVICE:BAUD",
    )
    peer: str = Field(
        "",
        description="udpin only: the one HOST:PORT (an IP address) to talk to, fixed up front;"
        " empty: lock onto the first address that sends the autopilot's HEARTBEAT",
    )
    source_system: int = Field(255, ge=1, le=255, description="our sysid: ArduSub's GCS id")
    source_component: int = Field(191, ge=1, le=255, description="MAV_COMP_ID_ONBOARD_COMPUTER")
    target_system: int = Field(1, ge=1, le=255, description="the autopilot's sysid (MAV_SYSID)")
    target_component: int = Field(1, ge=0, le=255, description="the autopilot's component id")
    heartbeat_rate_hz: float = Field(1.0, ge=0.2, le=10.0, description="our HEARTBEAT rate")
    heartbeat_timeout_s: float = Field(
        3.0, ge=1.5, le=30.0, description="autopilot HEARTBEAT silence that counts as link loss"
    )
    silence_timeout_s: float | None = Field(
        None,
        ge=0.1,
        le=30.0,
        description="also link loss after this long without any autopilot message (off: None)",
    )
    command_timeout_s: float = Field(0.5, gt=0.0, le=10.0, description="wait for COMMAND_ACK")
    command_retries: int = Field(3, ge=0, le=10, description="resends after an ACK timeout")
    arm_attempts: int = Field(
        5, ge=1, le=60, description="arm tries while ArduSub refuses (boot: 'Battery unhealthy')"
    )
    arm_retry_interval_s: float = Field(0.75, gt=0.0, le=10.0)
    confirm_timeout_s: float = Field(
        2.0, gt=0.0, le=10.0, description="wait for HEARTBEAT to show an accepted arm/mode"
    )
    streams: dict[str, float] = Field(
        default_factory=lambda: dict(DEFAULT_STREAMS),
        description="message name -> Hz, requested with SET_MESSAGE_INTERVAL",
    )
    telemetry: tuple[str, ...] = Field(
        (
            "ATTITUDE",
            "VFR_HUD",
            "SCALED_PRESSURE",
            "SCALED_PRESSURE2",
            "SYS_STATUS",
            "SERVO_OUTPUT_RAW",
            "RC_CHANNELS",
            "GLOBAL_POSITION_INT",
            "DISTANCE_SENSOR",
            "BATTERY_STATUS",
        ),
        description="message names decoded and fanned out on Topics.TELEMETRY",
    )
    signing_key_file: str = Field(
        "",
        description="MAVLink 2 signing key file (owner-only: mode 0600 or stricter); empty: off."
        " 32 raw bytes, 64 hex digits, or a passphrase (SHA-256, as MAVProxy's 'signing setup')",
    )
    signing_link_id: int = Field(0, ge=0, le=255, description="our signing link id")
    signing_accept_unsigned: bool = Field(
        False, description="also accept unsigned frames from the autopilot (migration only)"
    )
    rc_override_time_max_s: float = Field(
        0.5,
        gt=0.0,
        le=60.0,
        description="longest RC_OVERRIDE_TIME accepted: how long ArduSub keeps driving on our"
        " last override once nothing we send arrives (the 'link killed' promise)",
    )
    rc_override_time_check: Literal["warn", "refuse", "off"] = Field(
        "warn",
        description="before arming, read RC_OVERRIDE_TIME: warn (structured log) or refuse to"
        " arm when it is above rc_override_time_max_s, negative, 0 or unreadable",
    )
    output: OutputConfig = OutputConfig()
    direct_thrusters: bool = Field(
        False, description="drive each thruster with DO_MOTOR_TEST instead of RC override"
    )
    thrusters: DirectThrusterConfig = DirectThrusterConfig()

    @field_validator("streams")
    @classmethod
    def _check_streams(cls, streams: dict[str, float]) -> dict[str, float]:
        for name, hz in streams.items():
            _check_message_name(name)
            if not 0.0 < hz <= 200.0:
                msg = f"{name} = {hz}: need 0 < Hz <= 200"
                raise ValueError(msg)
        return streams

    @field_validator("peer")
    @classmethod
    def _check_peer(cls, peer: str, info: ValidationInfo) -> str:
        if not peer:
            return peer
        host, _ = parse_peer(peer)  # ValueError: the rule, for the config error
        connection = info.data.get("connection")  # absent when it failed its own check
        if connection is None:
            return peer
        kind, _, rest = connection.partition(":")
        if kind != "udpin":
            msg = (
                f"peer needs a udpin: connection (connection = {connection!r} talks to one"
                " address already); remove peer or listen with udpin:HOST:PORT"
            )
            raise ValueError(msg)
        try:
            bind = ipaddress.ip_address(rest.rpartition(":")[0].strip("[]"))
        except ValueError:
            return peer  # a host name to bind to: the socket decides
        if bind.version != ipaddress.ip_address(host).version:
            msg = f"a udpin socket on {bind} never hears from {host} (IPv4 and IPv6 differ)"
            raise ValueError(msg)
        return peer

    @field_validator("telemetry")
    @classmethod
    def _check_telemetry(cls, names: tuple[str, ...]) -> tuple[str, ...]:
        for name in names:
            _check_message_name(name)
        return names

    @model_validator(mode="after")
    def _check(self) -> VehicleConfig:
        if self.backend == "mavsdk":
            # What MAVSDK-Python 4.1 cannot do (rovapp/vehicle/mavsdk_backend.py): refused
            # here, not found out in flight.
            if self.signing_key_file:
                msg = (
                    "signing_key_file needs backend = 'pymavlink': MAVSDK-Python 4.1 has no"
                    " MAVLink signing"
                )
                raise ValueError(msg)
            if self.connection.startswith("udpin:") or self.peer:
                msg = (
                    f"connection = {self.connection!r} with backend = 'mavsdk': MAVSDK does not"
                    " say which address a message came from, so the udpin peer lock cannot be"
                    " kept (docs/security.md); use udpout:HOST:PORT (a BlueOS or"
                    " mavlink-router udpin endpoint), tcp:HOST:PORT or serial:DEVICE:BAUD, or"
                    " backend = 'pymavlink'"
                )
                raise ValueError(msg)
        return self
