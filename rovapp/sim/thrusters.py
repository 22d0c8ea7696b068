"""T200 thrusters on the BlueROV2 vectored frame: PWM → thrust → body wrench.

The thrust of one T200 is read off Blue Robotics' chart (:mod:`rovapp.sim.t200_chart`) by
linear interpolation in PWM and in supply voltage; the chart already contains the dead band
(zero thrust within about ±25 µs of 1500 µs at 16 V) and the asymmetry between forward and
reverse. Each thruster follows its commanded thrust with a first-order lag. The frame geometry
is the standard (non-Heavy) BlueROV2: ArduSub's ``AP_Motors6DOF`` vectored factors, thruster
positions of the ``blue`` Gazebo model converted to body FRD.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from rovapp.sim.t200_chart import (
    PWM_START_US,
    PWM_STEP_US,
    THRUST_KGF_BY_VOLTAGE,
    at_pwm,
    at_voltage,
)

__all__ = [
    "KGF_TO_N",
    "THRUSTER_DIRECTIONS",
    "THRUSTER_POSITIONS_M",
    "VECTORED_FACTORS",
    "T200Curve",
    "ThrusterBank",
]

KGF_TO_N = 9.80665

#: ArduSub vectored frame (``FRAME_CONFIG`` = 1) mixer factors per motor 1..6:
#: (roll, pitch, yaw, throttle, forward, lateral).
VECTORED_FACTORS: tuple[tuple[float, float, float, float, float, float], ...] = (
    (0.0, 0.0, 1.0, 0.0, -1.0, 1.0),
    (0.0, 0.0, -1.0, 0.0, -1.0, -1.0),
    (0.0, 0.0, -1.0, 0.0, 1.0, 1.0),
    (0.0, 0.0, 1.0, 0.0, 1.0, -1.0),
    (1.0, 0.0, 0.0, -1.0, 0.0, 0.0),
    (-1.0, 0.0, 0.0, -1.0, 0.0, 0.0),
)

_S = 1.0 / math.sqrt(2.0)
#: Unit force direction (body FRD) of a positive command on each motor; it follows from the
#: mixer factors (forward +1 on all four horizontals must push the vehicle forward, yaw +1 must
#: turn it clockwise) and the vertical thrusters push down for a positive command.
THRUSTER_DIRECTIONS: tuple[tuple[float, float, float], ...] = (
    (-_S, _S, 0.0),
    (-_S, -_S, 0.0),
    (_S, _S, 0.0),
    (_S, -_S, 0.0),
    (0.0, 0.0, 1.0),
    (0.0, 0.0, 1.0),
)
#: Thruster positions (body FRD, m) of the standard BlueROV2.
THRUSTER_POSITIONS_M: tuple[tuple[float, float, float], ...] = (
    (0.14, 0.092, 0.0),
    (0.14, -0.092, 0.0),
    (-0.15, 0.092, 0.0),
    (-0.15, -0.092, 0.0),
    (0.0, 0.109, -0.077),
    (0.0, -0.109, -0.077),
)


class T200Curve:
    """Thrust (N) of one T200 as a function of PWM at a fixed supply voltage.

    Args:
        voltage_v: supply voltage; the chart's 10..20 V curves are interpolated linearly and
            clamped outside that span.
    """

    __slots__ = ("_last", "_table", "voltage_v")

    def __init__(self, voltage_v: float) -> None:
        self.voltage_v = voltage_v
        self._table = tuple(KGF_TO_N * x for x in at_voltage(THRUST_KGF_BY_VOLTAGE, voltage_v))
        self._last = len(self._table) - 1

    def thrust_n(self, pwm_us: float) -> float:
        """Steady-state thrust in newtons along the thruster's positive axis."""
        return at_pwm(self._table, pwm_us)


class ThrusterBank:
    """The six thrusters: commanded PWM, lagged thrust and the resulting body wrench.

    Args:
        voltage_v: battery voltage.
        time_constant_s: first-order thrust response time constant (0 = instantaneous).
        reversed_motors: motors (1-based) whose positive command is the weak T200 direction.
        pwm_limits_us: (min, max) PWM the ESCs accept; commands are clamped into it.
    """

    __slots__ = (
        "_curve",
        "_map",
        "_pwm",
        "_reversed",
        "_target",
        "_tau",
        "_thrust",
        "pwm_limits_us",
    )

    def __init__(
        self,
        voltage_v: float,
        time_constant_s: float,
        reversed_motors: Sequence[int] = (),
        pwm_limits_us: tuple[float, float] = (1100.0, 1900.0),
    ) -> None:
        self._curve = T200Curve(voltage_v)
        self._tau = time_constant_s
        self._reversed = tuple(i + 1 in reversed_motors for i in range(6))
        self.pwm_limits_us = pwm_limits_us
        self._pwm = [1500.0] * 6
        self._target: list[float] = []  # filled by _retarget below
        self._thrust = [0.0] * 6
        # Wrench per newton of each thruster: (F, r × F) in body FRD.
        rows = []
        for (dx, dy, dz), (px, py, pz) in zip(
            THRUSTER_DIRECTIONS, THRUSTER_POSITIONS_M, strict=True
        ):
            rows.append((dx, dy, dz, py * dz - pz * dy, pz * dx - px * dz, px * dy - py * dx))
        self._map = tuple(rows)
        self._retarget()

    @property
    def voltage_v(self) -> float:
        """Supply voltage the thrust curve is evaluated at."""
        return self._curve.voltage_v

    @voltage_v.setter
    def voltage_v(self, value: float) -> None:
        self._curve = T200Curve(value)
        self._retarget()

    @property
    def pwm(self) -> tuple[float, ...]:
        """Commanded PWM of motors 1..6 after clamping, µs."""
        return tuple(self._pwm)

    @property
    def thrust_n(self) -> tuple[float, ...]:
        """Current (lagged) thrust of motors 1..6 along their positive axes, N."""
        return tuple(self._thrust)

    def set_pwm(self, pwm: Sequence[float]) -> None:
        """Command the six ESCs (µs, motor order 1..6); values are clamped to the limits."""
        lo, hi = self.pwm_limits_us
        cur, target, reverse = self._pwm, self._target, self._reversed
        curve = self._curve
        table, last = curve._table, curve._last
        for i in range(6):
            p = min(max(float(pwm[i]), lo), hi)
            # The target is a function of the PWM and the curve (_retarget keeps it so when the
            # curve changes): an unchanged command keeps its target. The autopilot sends all six
            # on every 100 Hz tick, and usually only some of them move.
            if p != cur[i]:
                cur[i] = p
                # A reversed propeller gives the chart's reverse thrust for a forward command.
                # T200Curve.thrust_n written out (a call per moved motor at 100 Hz): the same
                # operations, so the same thrust.
                pos = ((3000.0 - p if reverse[i] else p) - PWM_START_US) / PWM_STEP_US
                if pos <= 0.0:
                    t = table[0]
                elif pos >= last:
                    t = table[last]
                else:
                    k = int(pos)
                    t = table[k] + (pos - k) * (table[k + 1] - table[k])
                target[i] = -t if reverse[i] else t

    def _retarget(self) -> None:
        thrust = self._curve.thrust_n
        self._target = [
            -thrust(3000.0 - p) if rev else thrust(p)
            for p, rev in zip(self._pwm, self._reversed, strict=True)
        ]

    def reset(self) -> None:
        """Neutral commands and zero thrust."""
        self.set_pwm((1500.0,) * 6)
        self._thrust = [0.0] * 6

    def update(self, dt: float) -> tuple[float, float, float, float, float, float]:
        """Advance the thrust lag by ``dt`` and return the body wrench (X, Y, Z, K, M, N)."""
        # Exact discretisation of the first-order lag: stable for any dt.
        a = 1.0 - math.exp(-dt / self._tau) if self._tau > 0.0 else 1.0
        fx = fy = fz = mx = my = mz = 0.0
        thrust, target, m = self._thrust, self._target, self._map
        for i in range(6):
            t = thrust[i] + a * (target[i] - thrust[i])
            thrust[i] = t
            if t != 0.0:
                row = m[i]
                fx += row[0] * t
                fy += row[1] * t
                fz += row[2] * t
                mx += row[3] * t
                my += row[4] * t
                mz += row[5] * t
        return (fx, fy, fz, mx, my, mz)
