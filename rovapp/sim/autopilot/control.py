"""Stabilised modes: level hold, heading hold and depth hold, in the shape of ArduSub's loops.

Not a port of ArduSub's controllers (AC_AttitudeControl, AC_PosControl); a small cascade with
the same observable behaviour: sticks give angles / yaw rate / climb rate, neutral sticks hold
the current heading and depth, and the integrator learns the vehicle's buoyancy so depth hold
pushes down steadily (contract §7: servo5/6 ≈ 1530 at neutral).
"""

from __future__ import annotations

import math
from typing import Final, NamedTuple

from rovapp.sim.autopilot.constants import Mode

__all__ = ["Axes", "Estimate", "ModeController"]

#: Stick dead zone (ArduSub RC dead zone 30 µs of 400).
DEAD_ZONE: Final = 30 / 400
#: Yaw stick dead zone and full-stick yaw-rate target in stabilised modes, fitted to ArduSub
#: 4.7 SITL on rovapp's physics (ALT_HOLD, steady rate against ch4: 1525 → 2.5 °/s, 1535 → 5.7,
#: 1545 → 9.5, 1560 → 16, 1580 → 23.8, 1600 → 32, 1700 → 72.4): 0.40 °/s per µs past 20 µs,
#: though RC4_DZ reads 40 (ALT_HOLD steady-rate probes on SITL, 2026-12-21). The loop below
#: The rate loop's integrator takes the steady rate to the target, as the firmware's does.
YAW_DEAD_ZONE: Final = 20 / 400
MAX_YAW_RATE: Final = math.radians(153.0)
#: Yaw-rate integral gain: yaw demand per rad of accumulated rate error.
YAW_KI: Final = 1.0
#: Full-stick angle target for roll (ANGLE_MAX-like).
MAX_ANGLE: Final = math.radians(30.0)
#: Full-stick climb rate in ALT_HOLD (PILOT_SPEED_UP = 200 cm/s at 0.25 stick gives 0.5 m/s).
MAX_CLIMB: Final = 2.0
SURFACE_CLIMB: Final = 0.5
#: Yaw demand per rad/s of yaw rate, from the manual-mode response (0.25 → 38.7 °/s).
YAW_FF: Final = 0.25 / math.radians(38.7)
#: After the yaw stick returns to neutral, ArduSub commands zero yaw rate for this long and
#: then holds the heading it reached (``mode_stabilize.cpp``/``mode_althold.cpp``: "give 250ms
#: to slow down, then set target heading"); measured on the real firmware
#: (bench/sitl_fidelity.py), the vehicle turns on past the release heading as a result.
YAW_RELEASE_S: Final = 0.25
#: Time constant of the yaw-rate target's first-order shaping (ArduPilot shapes pilot input,
#: ``ATC_INPUT_TC``); fitted to the real firmware's rise time and stop (bench/sitl_fidelity.py).
YAW_TC: Final = 0.1
#: The same while the target slows the turn down: the real firmware stops a turn much more
#: gently than it starts one (≈ 0.9 s from 32 °/s to < 1 °/s against a 0.12 s rise).
YAW_TC_STOP: Final = 0.3


# NamedTuples rather than frozen dataclasses: both are built on every 100 Hz tick, and a frozen
# dataclass's __init__ pays an object.__setattr__ per field (~1 % of the lockstep demo).
class Axes(NamedTuple):
    """Normalised pilot demands in -1..1 (throttle > 0 = up)."""

    roll: float = 0.0
    pitch: float = 0.0
    yaw: float = 0.0
    throttle: float = 0.0
    forward: float = 0.0
    lateral: float = 0.0


class Estimate(NamedTuple):
    """What the autopilot believes: attitude (rad), body rates (rad/s), altitude and climb (m)."""

    roll: float
    pitch: float
    yaw: float
    p: float
    q: float
    r: float
    alt: float
    climb: float


def _wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


def _dz(v: float) -> float:
    if abs(v) <= DEAD_ZONE:
        return 0.0
    return math.copysign((abs(v) - DEAD_ZONE) / (1 - DEAD_ZONE), v)


def _clip(v: float, lim: float = 1.0) -> float:
    return max(-lim, min(lim, v))


class ModeController:
    """Turns pilot axes into motor demands for the current mode.

    Args:
        kp_alt: climb rate (m/s) per metre of depth error.
        kp_climb: throttle per m/s of climb-rate error.
        ki_climb: integral throttle per m of accumulated climb-rate error.
        kp_heading: yaw rate (rad/s) per rad of heading error.
        kp_yaw_rate: yaw demand per rad/s of yaw-rate error.
        kp_roll: roll demand per rad of roll error.
        kd_roll: roll demand per rad/s of roll rate.
    """

    def __init__(
        self,
        *,
        kp_alt: float = 2.5,
        kp_climb: float = 4.0,
        ki_climb: float = 6.0,
        kp_heading: float = 1.0,
        kp_yaw_rate: float = 0.5,
        kp_roll: float = 1.5,
        kd_roll: float = 0.3,
    ) -> None:
        self._kp_alt, self._kp_climb, self._ki_climb = kp_alt, kp_climb, ki_climb
        self._kp_heading, self._kp_yaw_rate = kp_heading, kp_yaw_rate
        self._kp_roll, self._kd_roll = kp_roll, kd_roll
        self._alt_target: float | None = None
        self._heading_target: float | None = None
        self._thr_i = 0.0
        #: Time since the yaw stick was last out of its dead zone (s).
        self._since_yaw = math.inf
        #: The shaped yaw-rate target (rad/s).
        self._rate_cmd = 0.0
        self._yaw_i = 0.0

    @property
    def alt_target(self) -> float | None:
        """Altitude (negative depth, m) being held, if any."""
        return self._alt_target

    @property
    def heading_target(self) -> float | None:
        """Heading (rad) being held, if any."""
        return self._heading_target

    def reset(self) -> None:
        """Forget targets (mode change, arming): the next update captures the current state."""
        self._alt_target = None
        self._heading_target = None
        self._thr_i = 0.0
        self._since_yaw = math.inf  # a new mode holds the heading it starts with
        self._rate_cmd = 0.0
        self._yaw_i = 0.0

    def update(self, mode: int, sticks: Axes, est: Estimate, dt: float) -> Axes:
        """Return motor demands for ``mode`` given the pilot's ``sticks``."""
        if mode in (Mode.MANUAL, Mode.ACRO):
            return sticks
        # The roll and yaw loops written out (with _dz and _clip): nine calls fewer on every
        # 100 Hz tick, the same operations in the same order; tests/sim/test_device_fast_paths.py
        # keeps the plain form and compares.
        dz = DEAD_ZONE
        # roll: _clip(kp (target - roll) - kd p, 0.5), target = _dz(stick) * MAX_ANGLE
        v = sticks.roll
        a = abs(v)
        target = 0.0 if a <= dz else math.copysign((a - dz) / (1 - dz), v)
        target *= MAX_ANGLE
        roll = max(-0.5, min(0.5, self._kp_roll * (target - est.roll) - self._kd_roll * est.p))
        # yaw
        v = sticks.yaw
        a = abs(v)
        ydz = YAW_DEAD_ZONE
        demand = 0.0 if a <= ydz else math.copysign((a - ydz) / (1 - ydz), v)
        if demand != 0.0:
            self._heading_target = None
            self._since_yaw = 0.0
            rate_target = demand * MAX_YAW_RATE
        else:
            self._since_yaw += dt
            if self._since_yaw < YAW_RELEASE_S:
                rate_target = 0.0  # slow down first; the heading to hold is taken after
            else:
                if self._heading_target is None:
                    self._heading_target = est.yaw
                rate_target = self._kp_heading * _wrap(self._heading_target - est.yaw)
        prev = self._rate_cmd
        tc = YAW_TC_STOP if abs(rate_target) < abs(prev) else YAW_TC
        cmd = self._rate_cmd = prev + (rate_target - prev) * min(1.0, dt / tc)
        err = cmd - est.r
        # the rate loop's integrator (ArduSub's rate PID has one): it pushes through the T200
        # dead band at small rates and takes the steady rate to the target exactly
        self._yaw_i = max(-0.3, min(0.3, self._yaw_i + YAW_KI * err * dt))
        yaw = max(-1.0, min(1.0, YAW_FF * cmd + self._kp_yaw_rate * err + self._yaw_i))
        if mode == Mode.STABILIZE:
            throttle = sticks.throttle
        else:
            throttle = self._depth(mode, sticks.throttle, est, dt)
        return Axes(roll, 0.0, yaw, throttle, sticks.forward, sticks.lateral)

    def _depth(self, mode: int, stick: float, est: Estimate, dt: float) -> float:
        demand = _dz(stick)
        if mode == Mode.SURFACE:
            self._alt_target = None
            climb_target = SURFACE_CLIMB if est.alt < -0.05 else 0.0
        elif demand != 0.0:
            self._alt_target = None
            climb_target = demand * MAX_CLIMB
        else:
            if self._alt_target is None:
                self._alt_target = est.alt
            climb_target = _clip(self._kp_alt * (self._alt_target - est.alt), MAX_CLIMB * 0.5)
        err = climb_target - est.climb
        self._thr_i = _clip(self._thr_i + self._ki_climb * err * dt, 0.5)
        return _clip(self._kp_climb * err + self._thr_i)
