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
    demand = (roll, pitch, yaw, throttle, forward, lateral)
    out: list[float] = []
    for factors in FACTORS:
        u = sum(f * v for f, v in zip(factors, demand, strict=True))
        u = max(-1.0, min(1.0, u))
        out.append(1500.0 + 400.0 * u)
    return out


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
