"""Builders of the telemetry messages from one snapshot of the emulated autopilot."""

from __future__ import annotations

import math
from typing import Any, Final, NamedTuple

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from rovapp.sim.battery import BatteryStatus
from rovapp.sim.state import GroundTruth

__all__ = ["SITL_ORIGIN", "TelemetryContext", "autopilot_version", "build", "truth_label"]

M = mavlink
#: Latitude/longitude (deg) the tank origin maps to in SIMSTATE: ArduPilot SITL's default home,
#: the location the contract's SITL run reported.
SITL_ORIGIN: Final = (33.8103130, -118.3938670)
_EARTH_R: Final = 6_378_137.0
# SYS_STATUS sensor bit fields as ArduSub 4.7 reports them (contract appendix A).
_SENSORS_PRESENT: Final = 322043183
_SENSORS_ENABLED: Final = (302095663, 320970031)  # disarmed, armed
_SENSORS_HEALTH: Final = (319921455, 322018607)
#: ArduSub 4.7.0 as AUTOPILOT_VERSION encodes it (contract §0).
FLIGHT_SW_VERSION: Final = 0x04070000
CAPABILITIES: Final = 63975
CUSTOM_VERSION: Final = b"90700977"


# A NamedTuple, not a frozen dataclass: one is built on every tick that streams something, and
# a frozen dataclass's __init__ pays an object.__setattr__ for each of these 19 fields.
class TelemetryContext(NamedTuple):
    """Everything a telemetry message may report, captured at one instant."""

    time_boot_ms: int
    armed: bool
    mode: int
    base_mode: int
    system_status: int
    attitude: tuple[float, float, float]
    rates: tuple[float, float, float]
    yaw: float
    alt: float
    climb: float
    groundspeed: float
    throttle_pct: int
    channels: tuple[int, ...]
    servos: tuple[int, ...]
    pressure_hpa: float
    temperature_cdeg: int
    internal_pressure_hpa: float
    battery: BatteryStatus
    truth: GroundTruth | None


def _latlon(x: float, y: float) -> tuple[float, float]:
    lat0, lon0 = SITL_ORIGIN
    lat = lat0 + math.degrees(x / _EARTH_R)
    lon = lon0 + math.degrees(y / (_EARTH_R * math.cos(math.radians(lat0))))
    return lat, lon


def autopilot_version() -> Any:
    """AUTOPILOT_VERSION as ArduSub 4.7.0-dev answers it."""
    return M.MAVLink_autopilot_version_message(
        CAPABILITIES,
        FLIGHT_SW_VERSION,
        0,
        0,
        0,
        list(CUSTOM_VERSION),
        [0] * 8,
        [0] * 8,
        0,
        0,
        0,
        [0] * 18,
    )


def build(msg_id: int, c: TelemetryContext) -> Any:
    """Build message ``msg_id`` from ``c``; ``None`` if it has nothing to say (no truth)."""
    roll, pitch, _ = c.attitude
    if msg_id == M.MAVLINK_MSG_ID_HEARTBEAT:
        return M.MAVLink_heartbeat_message(
            M.MAV_TYPE_SUBMARINE,
            M.MAV_AUTOPILOT_ARDUPILOTMEGA,
            c.base_mode,
            c.mode,
            c.system_status,
            3,
        )
    if msg_id == M.MAVLINK_MSG_ID_SYS_STATUS:
        armed = 1 if c.armed else 0
        return M.MAVLink_sys_status_message(
            _SENSORS_PRESENT,
            _SENSORS_ENABLED[armed],
            _SENSORS_HEALTH[armed],
            0,
            round(c.battery.voltage_v * 1000),
            round(c.battery.current_a * 100) if c.battery.measured else 0,
            round(c.battery.remaining_pct) if c.battery.measured else 100 - armed,
            0,
            0,
            0,
            0,
            0,
            0,
        )
    if msg_id == M.MAVLINK_MSG_ID_ATTITUDE:
        return M.MAVLink_attitude_message(c.time_boot_ms, roll, pitch, c.yaw, *c.rates)
    if msg_id == M.MAVLINK_MSG_ID_VFR_HUD:
        heading = int(math.degrees(c.yaw) % 360.0)
        return M.MAVLink_vfr_hud_message(
            c.groundspeed, c.groundspeed, heading, c.throttle_pct, c.alt, c.climb
        )
    if msg_id == M.MAVLINK_MSG_ID_SCALED_PRESSURE:
        return M.MAVLink_scaled_pressure_message(c.time_boot_ms, c.internal_pressure_hpa, 0.0, 3000)
    if msg_id == M.MAVLINK_MSG_ID_SCALED_PRESSURE2:
        return M.MAVLink_scaled_pressure2_message(
            c.time_boot_ms, c.pressure_hpa, 0.0, c.temperature_cdeg
        )
    if msg_id == M.MAVLINK_MSG_ID_SCALED_PRESSURE3:
        # no third barometer: ArduSub streams it anyway with press_abs 0, temperature 4001
        return M.MAVLink_scaled_pressure3_message(c.time_boot_ms, 0.0, 0.0, 4001)
    if msg_id == M.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW:
        # time_usec is uint32: it wraps after 71.6 min, as ArduSub's micros() does (the soak
        # crashed the emulator at t = 4295 s before this mask).
        usec = (c.time_boot_ms * 1000) & 0xFFFFFFFF
        return M.MAVLink_servo_output_raw_message(usec, 0, *c.servos)
    if msg_id == M.MAVLINK_MSG_ID_RC_CHANNELS:
        chans = list(c.channels) + [0] * (18 - len(c.channels))
        return M.MAVLink_rc_channels_message(c.time_boot_ms, len(c.channels), *chans, 255)
    if msg_id == M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT:
        # no horizontal position source underwater: lat/lon 0, as on a BlueROV2 without DVL
        alt_mm = round(c.alt * 1000)
        return M.MAVLink_global_position_int_message(
            c.time_boot_ms,
            0,
            0,
            alt_mm,
            alt_mm,
            0,
            0,
            round(-c.climb * 100),
            round(math.degrees(c.yaw) % 360.0 * 100),
        )
    if msg_id == M.MAVLINK_MSG_ID_BATTERY_STATUS:
        # No cell monitoring: the pack's voltage in cell 0, the others UINT16_MAX (MAVLink's rule).
        b = c.battery
        cells = [min(round(b.voltage_v * 1000), 65534)] + [65535] * 9
        if not b.measured:  # no current sensor: consumption and current unknown (-1)
            return M.MAVLink_battery_status_message(0, 0, 0, 32767, cells, -1, -1, -1, 100, 0, 1)
        return M.MAVLink_battery_status_message(
            0,
            0,
            0,
            32767,
            cells,
            round(b.current_a * 100),
            round(b.consumed_mah),
            round(b.energy_j / 100.0),  # hJ
            round(b.remaining_pct),
            0,
            1,  # MAV_BATTERY_CHARGE_STATE_OK: ArduSub's BATT_LOW_VOLT failsafe is off by default
        )
    if msg_id == M.MAVLINK_MSG_ID_SYSTEM_TIME:
        return M.MAVLink_system_time_message(0, c.time_boot_ms)
    if msg_id == M.MAVLINK_MSG_ID_SIMSTATE:
        if c.truth is None:
            return None
        t = c.truth
        lat, lon = _latlon(t.position[0], t.position[1])
        return M.MAVLink_simstate_message(
            t.attitude[0],
            t.attitude[1],
            t.attitude[2],
            0.0,
            0.0,
            -9.80665,
            0.0,
            0.0,
            0.0,
            round(lat * 1e7),
            round(lon * 1e7),
        )
    if msg_id == M.MAVLINK_MSG_ID_DEBUG_VECT:
        if c.truth is None:
            return None
        x, y, z = c.truth.position
        return M.MAVLink_debug_vect_message(b"GT_NED", c.time_boot_ms * 1000, x, y, z)
    return None


def truth_label(c: TelemetryContext) -> Any:
    """DEBUG_VECT ``GT_WALL``: followed wall, label (0 wall, 1 corner), wall distance (m)."""
    if c.truth is None:
        return None
    t = c.truth
    return M.MAVLink_debug_vect_message(
        b"GT_WALL",
        c.time_boot_ms * 1000,
        float(t.followed_wall),
        float(t.label),
        t.wall_distance_m,
    )
