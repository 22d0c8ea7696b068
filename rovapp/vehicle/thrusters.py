"""Direct-thruster mode: our own allocation (vectored mixer + inverted T200 curve) per motor.

**Dangerous; off by default** (``[vehicle] direct_thrusters = false``). Read
``docs/vehicle-link.md`` first. In this mode ArduSub's mixer, its PWM limits per axis, its
pilot-gain scaling and its depth/heading stabilisation are bypassed: each thruster gets a PWM
from :data:`MAV_CMD_DO_MOTOR_TEST`. The contract did not exercise DO_MOTOR_TEST, so what ArduSub
does with it comes from reading ``ArduSub/motors.cpp`` (rov-domain.md §1.8) and is unverified:
the vehicle must be armed, the test must be refreshed at ≥ 2 Hz or ArduSub stops it (and may
disarm), a timed-out test starts a 10 s cooldown, and the motor index base is unclear.

Allocation: the ArduSub vectored-frame factors (``AP_Motors6DOF.cpp``, identical to the mixing
the contract measured) give each motor's share ``u_i`` of the body command; unlike ArduSub,
which clips each motor at ±1 separately (and so distorts the direction of a combined command),
all shares are scaled down together when one exceeds 1. Each ``u_i`` is a fraction of a
*symmetric* thrust limit (the T200 is ~25 % weaker in reverse), turned into PWM by inverting
the Blue Robotics T200 chart at the configured battery voltage.
"""

from __future__ import annotations

import bisect
import math

from rovapp.messages import FusedCommand
from rovapp.sim.t200_chart import PWM_START_US, PWM_STEP_US, THRUST_KGF_BY_VOLTAGE
from rovapp.vehicle.config import DirectThrusterConfig, OutputConfig
from rovapp.vehicle.link import VehicleLink
from rovapp.vehicle.output import neutral_channels

__all__ = ["VECTORED_FACTORS", "MotorTestWriter", "T200Inverse", "allocate"]

#: (yaw, throttle, forward, lateral) factor per motor 1..6 of ArduSub's vectored BlueROV2 frame;
#: throttle + = up (ArduSub's convention), roll/pitch are not driven by this app.
VECTORED_FACTORS: tuple[tuple[float, float, float, float], ...] = (
    (+1.0, 0.0, -1.0, +1.0),
    (-1.0, 0.0, -1.0, -1.0),
    (-1.0, 0.0, +1.0, +1.0),
    (+1.0, 0.0, +1.0, -1.0),
    (0.0, -1.0, 0.0, 0.0),
    (0.0, -1.0, 0.0, 0.0),
)


def allocate(cmd: FusedCommand) -> list[float]:
    """Each motor's demand in [-1, 1] for ``cmd`` (heave + = down, as on the bus).

    Shares above 1 scale the whole vector down, so the thrust direction is kept.
    """
    throttle = -cmd.heave  # bus heave is + down; ArduSub's throttle factor is for + up
    u = [
        y * cmd.yaw + t * throttle + f * cmd.surge + la * cmd.sway
        for y, t, f, la in VECTORED_FACTORS
    ]
    u = [0.0 if math.isnan(x) else x for x in u]
    peak = max(abs(x) for x in u)
    return [x / peak for x in u] if peak > 1.0 else u


class T200Inverse:
    """PWM for a wanted T200 thrust, by monotone interpolation of the chart.

    Args:
        voltage: supply voltage; must be one of the chart's voltages.
        max_fraction: the largest thrust ever asked for, as a fraction of the weaker
            (reverse) maximum, so that +u and -u give equal and opposite force.
    """

    def __init__(self, voltage: float, max_fraction: float) -> None:
        if voltage not in THRUST_KGF_BY_VOLTAGE:
            known = ", ".join(f"{v:g}" for v in sorted(THRUST_KGF_BY_VOLTAGE))
            raise ValueError(f"no T200 chart for {voltage} V (charts: {known})")
        kgf = THRUST_KGF_BY_VOLTAGE[voltage]
        pwm = [PWM_START_US + i * PWM_STEP_US for i in range(len(kgf))]
        self.limit_kgf = max_fraction * min(-kgf[0], kgf[-1])
        # Forward and reverse branches outside the dead band, each strictly monotone in |thrust|.
        self._fwd = [(k, p) for k, p in zip(kgf, pwm, strict=True) if p > 1500 and k > 0]
        self._rev = [(-k, p) for k, p in zip(kgf, pwm, strict=True) if p < 1500 and k < 0][::-1]

    @staticmethod
    def _lookup(branch: list[tuple[float, float]], thrust: float) -> float:
        thrusts = [k for k, _ in branch]
        i = bisect.bisect_left(thrusts, thrust)
        if i == 0:
            return branch[0][1]
        if i >= len(branch):
            return branch[-1][1]
        (k0, p0), (k1, p1) = branch[i - 1], branch[i]
        return p0 + (p1 - p0) * (thrust - k0) / (k1 - k0) if k1 != k0 else p1

    def pwm(self, u: float) -> int:
        """PWM for a demand ``u`` in [-1, 1] of the symmetric limit (0 gives 1500)."""
        u = max(-1.0, min(1.0, u))
        if u == 0.0:
            return 1500
        thrust = abs(u) * self.limit_kgf
        branch = self._fwd if u > 0 else self._rev
        return round(self._lookup(branch, thrust))


class MotorTestWriter:
    """Writer for :class:`~rovapp.vehicle.output.OutputStage`: one DO_MOTOR_TEST per motor.

    Every cycle it also sends a *neutral* RC override, so ArduSub's pilot-input failsafe
    (``FS_PILOT_INPUT``, 3 s without RC override or MANUAL_CONTROL) stays fed and, should the
    motor tests stop, the vehicle falls back to neutral sticks rather than to a stale override.
    """

    def __init__(
        self, link: VehicleLink, output: OutputConfig, config: DirectThrusterConfig
    ) -> None:
        self._link = link
        self._config = config
        self._neutral = neutral_channels(output)
        self._curve = T200Inverse(config.battery_voltage, config.max_thrust_fraction)
        # ArduSub stops a motor test after its timeout; 3 cycles' worth survives a lost frame.
        self._timeout_s = 3.0 / output.rate_hz
        self.last: list[int] = [1500] * len(VECTORED_FACTORS)

    def pwms(self, cmd: FusedCommand) -> list[int]:
        """PWM per motor 1..6 for ``cmd``, clamped to 1100..1900."""
        return [max(1100, min(1900, self._curve.pwm(u))) for u in allocate(cmd)]

    async def _send(self, pwms: list[int]) -> None:
        self.last = pwms
        session = self._link.session
        base = self._config.motor_index_base
        for i, pwm in enumerate(pwms):
            await self._link.send(session.motor_test(i + base, pwm, self._timeout_s))
        await self._link.send_rc_override(self._neutral)

    async def write(self, cmd: FusedCommand) -> None:
        """Send one motor test per thruster for ``cmd``."""
        await self._send(self.pwms(cmd))

    async def neutral(self) -> None:
        """Send 1500 to every thruster (and neutral sticks)."""
        await self._send([1500] * len(VECTORED_FACTORS))

    async def release(self) -> None:
        """Stop every thruster once: a motor test ends by itself, so stopping to send releases."""
        await self.neutral()
