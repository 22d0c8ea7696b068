"""ArduSub's vectored-frame motor mix (``AP_Motors6DOF.cpp``, FRAME_CONFIG=1)."""

from __future__ import annotations

from typing import Final

__all__ = ["FACTORS", "SERVO_COUNT", "mix", "servo_outputs"]

#: (roll, pitch, yaw, throttle, forward, lateral) factors of motors 1..6 (rov-domain.md §2.1).
FACTORS: Final[tuple[tuple[float, float, float, float, float, float], ...]] = (
    (0.0, 0.0, 1.0, 0.0, -1.0, 1.0),
    (0.0, 0.0, -1.0, 0.0, -1.0, -1.0),
    (0.0, 0.0, -1.0, 0.0, 1.0, 1.0),
    (0.0, 0.0, 1.0, 0.0, 1.0, -1.0),
    (1.0, 0.0, 0.0, -1.0, 0.0, 0.0),
    (-1.0, 0.0, 0.0, -1.0, 0.0, 0.0),
)
SERVO_COUNT: Final = 16
PWM_MIN: Final = 1100
PWM_MAX: Final = 1900


def mix(
    roll: float, pitch: float, yaw: float, throttle: float, forward: float, lateral: float
) -> list[float]:
    """Motor PWM (µs) for normalised demands in -1..1; throttle > 0 means *up*.

    Each output is the factor-weighted sum clipped to ±1, then ``1500 ± 400``, so ±100 µs of
    stick gives exactly ±100 µs on each thruster it drives and combinations add until clipped
    (the contract's mixing tables).
    """
    # FACTORS written out: every factor is 0 or ±1, so each sum below equals the
    # factor-weighted sum exactly for finite demands (a zero term can only flip the sign of a
    # zero sum, which 1500 + 400·u hides; the controller clips its outputs, so no NaN comes
    # here). tests/sim/test_fast_paths.py checks it against the generic form; the generator
    # over zip, 36 products a tick at 100 Hz, was ~3 % of the demo.
    return [
        _pwm(yaw - forward + lateral),
        _pwm(-yaw - forward - lateral),
        _pwm(-yaw + forward + lateral),
        _pwm(yaw + forward - lateral),
        _pwm(roll - throttle),
        _pwm(-roll - throttle),
    ]


def _pwm(u: float) -> float:
    """``1500 ± 400`` µs of a demand clipped to ±1 (as ``max(-1.0, min(1.0, u))`` clips)."""
    if u >= 1.0:
        return 1900.0
    if u <= -1.0:
        return 1100.0
    return 1500.0 + 400.0 * u


def servo_outputs(motors: list[float], camera_tilt: float) -> list[int]:
    """SERVO_OUTPUT_RAW servo1..16 as ArduSub fills them on a BlueROV2.

    servo1-6 thrusters, servo7 0 (unassigned), servo8 camera tilt, servo10 the same tilt
    (the transcript shows servo10 = servo8 in every sample; the contract text says "always
    1500", which only holds while the tilt is centred), every other output 0.
    """
    servos = [0] * SERVO_COUNT
    for i, pwm in enumerate(motors):
        servos[i] = round(pwm)
    servos[7] = round(camera_tilt)
    servos[9] = round(camera_tilt)
    return servos
