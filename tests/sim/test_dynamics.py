"""Physics sanity against hand calculations (thrust = damping, buoyancy = damping, ...)."""

from __future__ import annotations

import math

import pytest

from rovapp.sim import SimConfig, Simulation, StartPose
from rovapp.sim.config import TankConfig, VehicleConfig

G = 9.80665
RHO = 1028.0
# Blue Robotics T200 chart at 16 V, read by hand (kgf): 1400 µs reverse, 1600 µs forward.
T_REV_1400 = 0.48 * G
T_FWD_1600 = 0.60 * G
WU = VehicleConfig()  # Wu 2018 magnitudes: X_u 4.03, X_uu 18.18, Z_w 5.18, Z_ww 36.99, ...


def _quad_root(lin: float, quad: float, force: float) -> float:
    """Positive speed where lin*x + quad*x^2 = force."""
    return (-lin + math.sqrt(lin * lin + 4.0 * quad * force)) / (2.0 * quad)


def _open_water(**vehicle: object) -> SimConfig:
    # A big pool so steady states are reached before any wall; neutral buoyancy unless asked.
    veh: dict[str, object] = {"displaced_volume_m3": WU.mass_kg / RHO}
    veh.update(vehicle)
    return SimConfig(
        tank=TankConfig(length_x_m=100.0, width_y_m=100.0, depth_m=30.0),
        vehicle=VehicleConfig.model_validate(veh),
        start=StartPose(x_m=50.0, y_m=50.0, depth_m=10.0),
    )


def test_neutral_vehicle_stays_put() -> None:
    sim = Simulation(_open_water())
    sim.step(int(60.0 / sim.physics_dt))
    st = sim.state
    assert st.t == pytest.approx(60.0)
    assert st.position == pytest.approx((50.0, 50.0, 10.0), abs=1e-9)
    assert st.attitude == pytest.approx((0.0, 0.0, 0.0), abs=1e-12)
    assert st.collisions == 0


def test_steady_surge_speed_matches_thrust_equals_damping() -> None:
    sim = Simulation(_open_water())
    # Forward command as ArduSub mixes it: front pair reverse, rear pair forward.
    sim.set_motor_pwm([1400, 1400, 1600, 1600, 1500, 1500])
    sim.step(int(20.0 / sim.physics_dt))
    force = 2.0 * (T_REV_1400 + T_FWD_1600) / math.sqrt(2.0)
    expected = _quad_root(4.03, 18.18, force)
    u, v, w = sim.state.velocity
    assert expected == pytest.approx(0.8037, abs=1e-3)  # the hand calculation itself
    assert u == pytest.approx(expected, rel=2e-3)
    assert abs(v) < 1e-6
    # The CG below the origin couples the spin-up into a slowly damped pitch oscillation.
    assert abs(w) < 5e-3
    assert abs(sim.state.attitude[1]) < math.radians(2.0)
    assert sim.state.attitude[2] == pytest.approx(0.0, abs=1e-9)


def test_buoyant_rise_rate() -> None:
    # Default Wu 2018 vehicle: W = 11.5 g = 112.78 N, B = 114.8 N → 2.02 N net up.
    cfg = _open_water(displaced_volume_m3=114.8 / (RHO * G))
    sim = Simulation(cfg)
    sim.step(int(15.0 / sim.physics_dt))
    net = 114.8 - 11.5 * G
    expected = _quad_root(5.18, 36.99, net)
    assert expected == pytest.approx(0.1741, abs=1e-3)
    assert sim.state.velocity[2] == pytest.approx(-expected, rel=2e-3)
    assert sim.state.position[2] < 10.0 - 2.0


def test_steady_yaw_rate() -> None:
    sim = Simulation(_open_water())
    sim.set_motor_pwm([1600, 1400, 1400, 1600, 1500, 1500])
    sim.step(int(10.0 / sim.physics_dt))
    arm = (0.14 + 0.092) / math.sqrt(2.0) + (0.15 + 0.092) / math.sqrt(2.0)
    torque = (T_FWD_1600 + T_REV_1400) * arm
    expected = _quad_root(0.07, 1.55, torque)
    p, q, r = sim.state.rates
    assert r == pytest.approx(expected, rel=2e-3)
    assert abs(p) < 1e-6
    assert abs(q) < 1e-6
    # No net force: the vehicle spins on the spot.
    x, y, _ = sim.state.position
    assert math.hypot(x - 50.0, y - 50.0) < 1e-6


def test_vertical_thrusters_descend_and_roll_sign() -> None:
    sim = Simulation(_open_water())
    sim.set_motor_pwm([1500, 1500, 1500, 1500, 1600, 1600])  # positive = push down
    sim.step(int(5.0 / sim.physics_dt))
    assert sim.state.velocity[2] > 0.2
    sim.reset(StartPose(x_m=50.0, y_m=50.0, depth_m=10.0))
    sim.set_motor_pwm([1500, 1500, 1500, 1500, 1600, 1400])  # mixer roll +1: starboard down
    sim.step(int(1.0 / sim.physics_dt))
    assert sim.state.attitude[0] > 0.05


def test_lower_voltage_gives_less_thrust() -> None:
    fast = Simulation(_open_water())
    slow = Simulation(_open_water())
    slow.battery_voltage = 12.0
    for sim in (fast, slow):
        sim.set_motor_pwm([1400, 1400, 1600, 1600, 1500, 1500])
        sim.step(500)
    assert slow.state.velocity[0] < 0.9 * fast.state.velocity[0]


def test_dead_band_gives_no_motion() -> None:
    sim = Simulation(_open_water())
    sim.set_motor_pwm([1520, 1480, 1480, 1520, 1515, 1485])
    sim.step(500)
    assert sim.state.velocity == pytest.approx((0.0, 0.0, 0.0), abs=1e-12)


def test_pwm_is_clamped_and_validated() -> None:
    sim = Simulation(SimConfig())
    sim.set_motor_pwm([2000, 1000, 1500, 0, 1700, 1300])
    assert sim.motor_pwm == (1900.0, 1100.0, 1500.0, 1500.0, 1700.0, 1300.0)
    with pytest.raises(ValueError, match="6 motor"):
        sim.set_motor_pwm([1500] * 5)


def test_von_benzon_set_is_stable_and_slower() -> None:
    vb = VehicleConfig.von_benzon_2022()
    fields = {k: getattr(vb, k) for k in VehicleConfig.model_fields}
    fields["displaced_volume_m3"] = vb.mass_kg / RHO  # neutral, like the other runs
    fields["cb_m"] = (0.0, 0.0, 0.0)  # CB at CG: no restoring torque to disturb the check
    sim = Simulation(_open_water(**fields))
    sim.set_motor_pwm([1400, 1400, 1600, 1600, 1500, 1500])
    sim.step(int(20.0 / sim.physics_dt))
    force = 2.0 * (T_REV_1400 + T_FWD_1600) / math.sqrt(2.0)
    assert sim.state.velocity[0] == pytest.approx(_quad_root(13.7, 141.0, force), rel=5e-3)


def test_munk_moment_destabilises_pitch_at_speed_when_enabled() -> None:
    # The documented reason the Munk moment is off by default: (Z_ẇ − X_u̇)·u² ≈ 5.9 N m/rad at
    # 0.8 m/s against W·BG = 2.26 N m/rad, so the published model pitches over.
    sim = Simulation(_open_water(munk_moment=True))
    sim.set_motor_pwm([1400, 1400, 1600, 1600, 1500, 1500])
    sim.step(int(20.0 / sim.physics_dt))
    assert abs(sim.state.attitude[1]) > 0.1
