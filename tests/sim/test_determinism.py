"""Same seed and call sequence → identical run; independent streams per sensor."""

from __future__ import annotations

import numpy as np

from rovapp.sim import SimConfig, Simulation, StartPose


def _run(seed: int, *, extra_compass_reads: int = 0) -> list[object]:
    sim = Simulation(SimConfig(seed=seed, start=StartPose(x_m=1.0, y_m=0.7, depth_m=1.2)))
    out: list[object] = []
    sim.set_motor_pwm([1450, 1450, 1550, 1550, 1480, 1480])
    for k in range(20):
        sim.step(5)
        for _ in range(extra_compass_reads):
            sim.compass()
        out.append(sim.ping1d())
        out.append(sim.bar30())
        out.append(
            sim.ping360(
                300 + k, sample_period_ticks=400, number_of_samples=400, gain_setting=1
            ).tobytes()
        )
        out.append(sim.state)
    return out


def test_same_seed_same_run() -> None:
    assert _run(7) == _run(7)


def test_different_seed_different_noise() -> None:
    a, b = _run(7), _run(8)
    assert a != b
    # Physics does not depend on the seed.
    assert a[3] == b[3]


def test_reading_one_sensor_does_not_shift_another() -> None:
    a = _run(3)
    b = _run(3, extra_compass_reads=4)
    assert a == b


def test_profiles_are_not_constant() -> None:
    sim = Simulation(SimConfig())
    p1 = sim.ping360(300, sample_period_ticks=400, number_of_samples=400, gain_setting=1)
    p2 = sim.ping360(300, sample_period_ticks=400, number_of_samples=400, gain_setting=1)
    assert not np.array_equal(p1, p2)  # speckle and noise are fresh every ping
