"""The handful of ArduSub parameters the emulator honours, readable and settable over MAVLink."""

from __future__ import annotations

from typing import Final

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from rovapp.sim.endpoints_config import AutopilotSettings

__all__ = ["ParamTable"]

_INT8: Final = mavlink.MAV_PARAM_TYPE_INT8
_INT16: Final = mavlink.MAV_PARAM_TYPE_INT16
_REAL32: Final = mavlink.MAV_PARAM_TYPE_REAL32
#: Parameters a client may read but the emulator treats as fixed.
_READ_ONLY: Final = frozenset({"MAV_SYSID", "FRAME_CONFIG", "MOT_PWM_MIN", "MOT_PWM_MAX"})


class ParamTable:
    """Name → (value, MAV_PARAM_TYPE), in a fixed order so PARAM_REQUEST_LIST has indices.

    Args:
        settings: initial values.
        rc_receiver: whether a (simulated) RC receiver is fitted; ``SIM_RC_FAIL`` is its inverse.
    """

    def __init__(self, settings: AutopilotSettings, *, rc_receiver: bool) -> None:
        s = settings
        self._values: dict[str, tuple[float, int]] = {
            "MAV_SYSID": (s.sysid, _INT16),
            "MAV_GCS_SYSID": (s.gcs_sysid, _INT16),
            "FS_GCS_ENABLE": (s.fs_gcs_enable, _INT8),
            "FS_GCS_TIMEOUT": (s.fs_gcs_timeout, _REAL32),
            "FS_PILOT_INPUT": (s.fs_pilot_input, _INT8),
            "FS_PILOT_TIMEOUT": (s.fs_pilot_timeout, _REAL32),
            "RC_OVERRIDE_TIME": (s.rc_override_time, _REAL32),
            "JS_GAIN_DEFAULT": (s.js_gain, _REAL32),
            "JS_THR_GAIN": (s.js_thr_gain, _REAL32),
            "FRAME_CONFIG": (1, _INT8),
            "BARO_SPEC_GRAV": (s.baro_spec_grav, _REAL32),
            "SIM_RC_FAIL": (0 if rc_receiver else 1, _INT8),
            "MOT_PWM_MIN": (1100, _INT16),
            "MOT_PWM_MAX": (1900, _INT16),
        }
        #: Name → value, kept in step with :meth:`set`: a plain dict read for the autopilot's
        #: 100 Hz loop (a dozen lookups a tick through ``__getitem__`` add up).
        self.values: dict[str, float] = {name: v for name, (v, _) in self._values.items()}

    def __getitem__(self, name: str) -> float:
        return self._values[name][0]

    def __contains__(self, name: object) -> bool:
        return name in self._values

    def __len__(self) -> int:
        return len(self._values)

    def names(self) -> list[str]:
        """Parameter names in index order."""
        return list(self._values)

    def type_of(self, name: str) -> int:
        """MAV_PARAM_TYPE of ``name``."""
        return self._values[name][1]

    def set(self, name: str, value: float) -> bool:
        """Set a writable parameter (integers are rounded); False if unknown or read-only."""
        if name not in self._values or name in _READ_ONLY:
            return False
        ptype = self._values[name][1]
        self._values[name] = (float(value) if ptype == _REAL32 else round(value), ptype)
        self.values[name] = self._values[name][0]
        return True
