"""ArduSub numbers the emulator speaks: modes, flags, default stream rates, stream groups."""

from __future__ import annotations

from typing import Final

from pymavlink.dialects.v20 import ardupilotmega as mavlink

__all__ = [
    "DEFAULT_INTERVALS",
    "GUIDED_FLAG_MODES",
    "MODE_NAMES",
    "POSITION_MODES",
    "STREAM_GROUPS",
    "Mode",
]


class Mode:
    """ArduSub custom mode numbers (``ArduSub/mode.h``)."""

    STABILIZE: Final = 0
    ACRO: Final = 1
    ALT_HOLD: Final = 2
    AUTO: Final = 3
    GUIDED: Final = 4
    CIRCLE: Final = 7
    SURFACE: Final = 9
    POSHOLD: Final = 16
    MANUAL: Final = 19
    MOTOR_DETECT: Final = 20
    SURFTRAK: Final = 21


MODE_NAMES: Final[dict[int, str]] = {
    0: "STABILIZE",
    1: "ACRO",
    2: "ALT_HOLD",
    3: "AUTO",
    4: "GUIDED",
    7: "CIRCLE",
    9: "SURFACE",
    16: "POSHOLD",
    19: "MANUAL",
    20: "MOTOR_DETECT",
    21: "SURFTRAK",
}
#: Modes whose HEARTBEAT carries MAV_MODE_FLAG_GUIDED_ENABLED (contract: 89 / 217).
GUIDED_FLAG_MODES: Final = frozenset({Mode.GUIDED, Mode.CIRCLE, Mode.POSHOLD})
#: Modes that need a horizontal position estimate, which the simulated vehicle never has.
POSITION_MODES: Final = frozenset({Mode.AUTO, Mode.GUIDED, Mode.CIRCLE, Mode.POSHOLD})

M = mavlink
#: Default stream intervals in seconds, as measured on ArduSub 4.7 (contract §1).
DEFAULT_INTERVALS: Final[dict[int, float]] = {
    M.MAVLINK_MSG_ID_HEARTBEAT: 1.0,
    M.MAVLINK_MSG_ID_SYS_STATUS: 0.5,
    M.MAVLINK_MSG_ID_ATTITUDE: 0.1,
    M.MAVLINK_MSG_ID_VFR_HUD: 0.1,
    M.MAVLINK_MSG_ID_SCALED_PRESSURE: 0.5,
    M.MAVLINK_MSG_ID_SCALED_PRESSURE2: 0.5,
    M.MAVLINK_MSG_ID_SCALED_PRESSURE3: 0.5,
    M.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW: 0.5,
    M.MAVLINK_MSG_ID_RC_CHANNELS: 0.5,
    M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 1 / 3,
    M.MAVLINK_MSG_ID_BATTERY_STATUS: 1 / 3,
    M.MAVLINK_MSG_ID_SYSTEM_TIME: 1 / 3,
    M.MAVLINK_MSG_ID_SIMSTATE: 0.1,
    M.MAVLINK_MSG_ID_DEBUG_VECT: 0.1,
}
#: REQUEST_DATA_STREAM groups (ArduPilot's MAVn_* stream sets, reduced to what we send).
STREAM_GROUPS: Final[dict[int, tuple[int, ...]]] = {
    M.MAV_DATA_STREAM_RAW_SENSORS: (
        M.MAVLINK_MSG_ID_SCALED_PRESSURE,
        M.MAVLINK_MSG_ID_SCALED_PRESSURE2,
        M.MAVLINK_MSG_ID_SCALED_PRESSURE3,
    ),
    M.MAV_DATA_STREAM_EXTENDED_STATUS: (M.MAVLINK_MSG_ID_SYS_STATUS,),
    M.MAV_DATA_STREAM_RC_CHANNELS: (
        M.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW,
        M.MAVLINK_MSG_ID_RC_CHANNELS,
    ),
    M.MAV_DATA_STREAM_POSITION: (M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,),
    M.MAV_DATA_STREAM_EXTRA1: (M.MAVLINK_MSG_ID_ATTITUDE, M.MAVLINK_MSG_ID_SIMSTATE),
    M.MAV_DATA_STREAM_EXTRA2: (M.MAVLINK_MSG_ID_VFR_HUD,),
    M.MAV_DATA_STREAM_EXTRA3: (
        M.MAVLINK_MSG_ID_BATTERY_STATUS,
        M.MAVLINK_MSG_ID_SYSTEM_TIME,
        M.MAVLINK_MSG_ID_DEBUG_VECT,
    ),
}
