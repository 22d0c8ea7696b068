"""Settings of the simulator's wire endpoints: ports, bind address, identities and rates.

These are the ``[sim.endpoints]`` table of ``config.toml``. Defaults follow what the real vehicle
offers (see ``docs/simulator-endpoints.md``): the vehicle pushes MAVLink to 127.0.0.1:14550, where
``rovapp run`` listens (``udpin:127.0.0.1:14550``), like BlueOS's "GCS Client Link"; clients that
send first (``udpout:``) use UDP 14551; TCP 5760 is SITL's port; Ping1D on 9090 and Ping360 on
9092 as BlueOS numbers them. Every socket binds to loopback unless configured otherwise, so a
simulator never leaks onto a network.
"""

from __future__ import annotations

from typing import Annotated

from pydantic import BaseModel, ConfigDict, Field

__all__ = ["AutopilotSettings", "EndpointsConfig"]


class AutopilotSettings(BaseModel):
    """ArduSub parameters the emulator honours (names as in ArduSub 4.7, old names in brackets).

    Attributes:
        sysid: ``MAV_SYSID`` [``SYSID_THISMAV``], the vehicle's system id.
        compid: the autopilot's component id.
        gcs_sysid: ``MAV_GCS_SYSID`` [``SYSID_MYGCS``]; only this sysid may drive the vehicle.
        rc_override_time: ``RC_OVERRIDE_TIME`` s; 0 disables overrides, negative never expires.
        fs_pilot_input: ``FS_PILOT_INPUT`` (0 off, 1 warn, 2 disarm).
        fs_pilot_timeout: ``FS_PILOT_TIMEOUT`` s.
        fs_gcs_enable: ``FS_GCS_ENABLE`` (0 off, 1 warn, 2 disarm).
        fs_gcs_timeout: ``FS_GCS_TIMEOUT`` s.
        js_gain: ``JS_GAIN_DEFAULT``, the pilot gain applied to MANUAL_CONTROL.
        js_thr_gain: ``JS_THR_GAIN``.
        baro_spec_grav: ``BARO_SPEC_GRAV``, the specific gravity used to turn pressure into depth.
        boot_time: seconds after start-up during which arming is refused, as on the real vehicle.
        ground_truth: also send the sim-only ground-truth messages (SIMSTATE, DEBUG_VECT "GT_*").
    """

    model_config = ConfigDict(frozen=True, extra="forbid")

    sysid: int = Field(1, ge=1, le=255)
    compid: int = Field(1, ge=1, le=255)
    gcs_sysid: int = Field(255, ge=1, le=255)
    rc_override_time: float = 3.0
    fs_pilot_input: int = Field(2, ge=0, le=2)
    fs_pilot_timeout: float = Field(3.0, gt=0.0, le=3.0)
    fs_gcs_enable: int = Field(2, ge=0, le=2)
    fs_gcs_timeout: float = Field(5.0, gt=0.0)
    js_gain: float = Field(0.5, ge=0.1, le=1.0)
    js_thr_gain: float = Field(1.0, gt=0.0, le=4.0)
    baro_spec_grav: float = Field(1.0, gt=0.0)
    boot_time: float = Field(2.0, ge=0.0)
    ground_truth: bool = True


class EndpointsConfig(BaseModel):
    """Where and how the simulator serves its endpoints.

    Attributes:
        bind_address: the address every server binds to (loopback by default).
        mavlink_udp_port: UDP port of the MAVLink server; clients send first (``udpout:``) and
            get telemetry back on the address they sent from. 0 picks a free port, ``None``
            opens no MAVLink UDP socket.
        mavlink_udp_out: ``host:port`` targets the vehicle pushes telemetry to without waiting
            for them, like BlueOS's "GCS Client Link" (for ``udpin:`` listeners: ``rovapp run``,
            QGroundControl, MAVSDK). Sent from the ``mavlink_udp_port`` socket.
        mavlink_tcp_port: TCP port of the MAVLink server (SITL's 5760), or ``None`` for none.
        ping1d_port: UDP port of the simulated Ping1D (BlueOS counts down from 9090).
        ping360_port: UDP port of the simulated Ping360 (BlueOS counts up from 9092).
        ping1d_forward_port: UDP port of the optional forward-looking Ping1D (BlueOS would
            give a second Ping1D 9091); served only when ``sim.sensors.ping1d_forward`` is
            enabled.
        peer_timeout: seconds after which a silent UDP client no longer gets telemetry.
        loop_rate_hz: highest rate of the simulator's frame (autopilot and device ticks); the
            frame is a whole number of physics steps, so it is at most the physics rate.
        autopilot: the emulated ArduSub's parameters.
        signing_key_file: MAVLink 2 signing key of the emulated autopilot (same rules and
            formats as ``[vehicle] signing_key_file``: owner-only, 32 raw bytes, 64 hex digits
            or a passphrase). Empty: no signing. Set, the autopilot signs what it sends and
            ignores unsigned, wrongly signed and replayed input, as ArduSub does.
        signing_unsigned_tcp: treat the TCP port as ArduPilot's channel 0 (SITL's SERIAL0,
            USB on a flight controller), where ArduPilot accepts unsigned frames even with
            signing on. Off by default: every link must sign.
    """

    model_config = ConfigDict(frozen=True, extra="forbid")

    bind_address: str = "127.0.0.1"
    mavlink_udp_port: int | None = Field(14551, ge=0, le=65535)
    mavlink_udp_out: tuple[Annotated[str, Field(pattern=r"^[^:\s]+:\d{1,5}$")], ...] = (
        "127.0.0.1:14550",
    )
    mavlink_tcp_port: int | None = Field(5760, ge=0, le=65535)
    ping1d_port: int | None = Field(9090, ge=0, le=65535)
    ping360_port: int | None = Field(9092, ge=0, le=65535)
    ping1d_forward_port: int | None = Field(9091, ge=0, le=65535)
    peer_timeout: float = Field(10.0, gt=0.0)
    loop_rate_hz: float = Field(200.0, gt=0.0, le=2000.0)
    autopilot: AutopilotSettings = AutopilotSettings()
    signing_key_file: str = ""
    signing_unsigned_tcp: bool = False
