"""T200 chart interpolation, thrust lag, frame geometry and config validation."""

from __future__ import annotations

import math

import pydantic
import pytest

from rovapp.sim import SimConfig, Simulation
from rovapp.sim.config import TankConfig, VehicleConfig
from rovapp.sim.thrusters import (
    KGF_TO_N,
    THRUSTER_DIRECTIONS,
    THRUSTER_POSITIONS_M,
    VECTORED_FACTORS,
    T200Curve,
    ThrusterBank,
)


@pytest.mark.parametrize(
    ("volts", "pwm", "kgf"),
    [
        (16.0, 1900, 5.25),  # chart end points (Blue Robotics t200_force_plot.js)
        (16.0, 1100, -4.07),
        (12.0, 1900, 3.71),
        (20.0, 1100, -5.04),
        (16.0, 1500, 0.0),
        (16.0, 1520, 0.0),  # dead band
        (16.0, 1480, 0.0),
        (15.0, 1900, (4.52 + 5.25) / 2),  # halfway between the 14 V and 16 V curves
    ],
)
def test_t200_curve(volts: float, pwm: float, kgf: float) -> None:
    assert T200Curve(volts).thrust_n(pwm) == pytest.approx(kgf * KGF_TO_N, abs=1e-9)


def test_t200_clamps_beyond_the_chart() -> None:
    c = T200Curve(16.0)
    assert c.thrust_n(1950) == c.thrust_n(1900)
    assert c.thrust_n(1000) == c.thrust_n(1100)


def test_t200_interpolates_between_chart_points() -> None:
    c = T200Curve(16.0)
    # 1598 lies halfway between chart points 1596 (0.56 kgf) and 1600 (0.60 kgf).
    assert c.thrust_n(1598) == pytest.approx(0.58 * KGF_TO_N)


def test_first_order_lag() -> None:
    bank = ThrusterBank(16.0, 0.1)
    bank.set_pwm([1900, 1500, 1500, 1500, 1500, 1500])
    for _ in range(10):  # 0.1 s in 10 ms steps = one time constant
        bank.update(0.01)
    assert bank.thrust_n[0] == pytest.approx(5.25 * KGF_TO_N * (1 - math.exp(-1)), rel=1e-9)


def test_reversed_motor_uses_reverse_curve() -> None:
    bank = ThrusterBank(16.0, 0.0, reversed_motors=(1,))
    bank.set_pwm([1900, 1900, 1500, 1500, 1500, 1500])
    bank.update(0.01)
    assert bank.thrust_n[0] == pytest.approx(4.07 * KGF_TO_N)
    assert bank.thrust_n[1] == pytest.approx(5.25 * KGF_TO_N)


def test_mixer_factors_match_geometry() -> None:
    # Unit commands through the factors give pure body forces/torques of the right sign.
    for axis, want in ((4, (1, 0, 0, 0)), (5, (0, 1, 0, 0)), (2, (0, 0, 0, 1))):
        fx = fy = nz = 0.0
        for factors, (dx, dy, _), (px, py, _) in zip(
            VECTORED_FACTORS, THRUSTER_DIRECTIONS, THRUSTER_POSITIONS_M, strict=True
        ):
            c = factors[axis]
            fx += c * dx
            fy += c * dy
            nz += c * (px * dy - py * dx)
        # Lateral leaves a 0.014 N m/N yaw residue: the rear pair sits 1 cm further aft.
        signs = tuple(int(math.copysign(1, x)) if abs(x) > 0.02 else 0 for x in (fx, fy, 0, nz))
        assert signs == want


def test_config_rejects_unknown_keys_and_bad_values() -> None:
    with pytest.raises(pydantic.ValidationError):
        SimConfig.model_validate({"tank": {"lenght_x_m": 3.0}})
    with pytest.raises(pydantic.ValidationError):
        TankConfig(water_density_kg_m3=500.0)
    with pytest.raises(pydantic.ValidationError):
        SimConfig(physics_rate_hz=5.0)
    cfg = SimConfig()
    with pytest.raises(pydantic.ValidationError):
        cfg.seed = 3  # type: ignore[misc]


def test_defaults_are_the_papers_tank_and_devices() -> None:
    cfg = SimConfig()
    assert (cfg.tank.length_x_m, cfg.tank.width_y_m, cfg.tank.depth_m) == (2.5, 2.5, 3.5)
    assert cfg.tank.water_density_kg_m3 == 1028.0
    assert cfg.sensors.ping360.sector_angles_deg == (180.0, 172.0, 164.0, 156.0, 148.0)
    assert cfg.sensors.ping360.beam_width_h_deg == 3.0
    assert cfg.sensors.compass.noise_rms_deg == 0.2
    assert cfg.vehicle == VehicleConfig()
    assert Simulation(cfg).physics_dt == pytest.approx(0.01)


def test_reset_clears_time_motion_and_collisions() -> None:
    sim = Simulation(SimConfig())
    sim.set_motor_pwm([1400, 1400, 1600, 1600, 1500, 1500])
    sim.step(600)
    assert sim.state.collisions >= 1
    sim.reset(SimConfig().start)
    st = sim.state
    assert (st.t, st.collisions, st.velocity) == (0.0, 0, (0.0, 0.0, 0.0))
    assert sim.motor_pwm == (1500.0,) * 6


@pytest.mark.parametrize(
    "bad",
    [
        {"vehicle": {"linear_damping": (4.0, 6.0, 5.0, 0.07, 0.07, -0.07)}},  # negative damping
        {"vehicle": {"inertia_kg_m2": (0.16, 0.0, 0.16)}},
        {"vehicle": {"thrusters": {"reversed_motors": (7,)}}},
        {"sensors": {"ping360": {"sector_angles_deg": (180.0, 400.0)}}},
        {"tank": {"obstacles": ({"kind": "box", "center_m": (1, 1, 1), "size_m": (0, 1, 1)},)}},
        {"tank": {"obstacles": ({"kind": "sphere", "center_m": (1, 1, 1)},)}},
    ],
)
def test_config_bounds(bad: dict[str, object]) -> None:
    with pytest.raises(pydantic.ValidationError):
        SimConfig.model_validate(bad)
