"""Statistics of the sensor models against their configured noise and physics."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rovapp.sim import SimConfig, Simulation, StartPose
from rovapp.sim.config import BoxObstacle, CompassConfig, Ping1DConfig, SensorsConfig, TankConfig
from rovapp.sim.echo_detect import detect_first_return, sample_spacing_m

TICKS, SAMPLES = 400, 400  # the paper's 7.5 mm spacing, 3 m
SPACING = sample_spacing_m(TICKS, 1500.0)


def _sim(**kw: object) -> Simulation:
    return Simulation(SimConfig.model_validate(kw))


def test_compass_noise_and_bias() -> None:
    sim = _sim(start=StartPose(yaw_deg=30.0))
    h = np.array([sim.compass() for _ in range(4000)])
    assert h.mean() == pytest.approx(30.0 + 0.5, abs=0.02)  # default bias 0.5°
    assert h.std() == pytest.approx(0.2, rel=0.06)  # 0.2° RMS


def test_compass_wraps_into_0_360() -> None:
    sensors = SensorsConfig(compass=CompassConfig(bias_deg=-1.0, noise_rms_deg=0.0))
    sim = _sim(sensors=sensors, start=StartPose(yaw_deg=0.5))
    assert sim.compass() == pytest.approx(359.5)


def test_bar30_pressure_depth_and_resolution() -> None:
    sim = _sim(start=StartPose(depth_m=2.0))
    readings = [sim.bar30() for _ in range(3000)]
    p = np.array([r.pressure_pa for r in readings])
    # Sensor port 5 cm above the body origin (body z = -0.05).
    expected = 101325.0 + 1028.0 * 9.80665 * (2.0 - 0.05)
    assert p.mean() == pytest.approx(expected, abs=1.0)
    assert np.allclose(np.round(p / 20.0) * 20.0, p)  # 0.2 mbar steps ≈ 2 mm of water
    assert p.std() == pytest.approx(math.sqrt(8.0**2 + 20.0**2 / 12.0), rel=0.1)
    assert np.mean([r.temperature_c for r in readings]) == pytest.approx(20.0, abs=0.01)


def test_ping1d_range_noise_and_dropouts() -> None:
    # Ping1D looks to port from body y = -0.17: 0.65 m to wall 4.
    sim = _sim(start=StartPose(x_m=1.25, y_m=0.82, depth_m=1.5))
    readings = [sim.ping1d() for _ in range(3000)]
    valid = [r for r in readings if r.valid]
    d = np.array([r.distance_m for r in valid])
    assert len(readings) - len(valid) == pytest.approx(30, abs=18)  # 1 % dropouts
    assert d.mean() == pytest.approx(0.65, abs=0.002)
    assert d.std() == pytest.approx(0.005 * 0.65, rel=0.2)
    assert all(r.confidence == 0 for r in readings if not r.valid)
    assert np.mean([r.confidence for r in valid]) > 80


def test_ping1d_blind_zone_is_invalid() -> None:
    sensors = SensorsConfig(ping1d=Ping1DConfig(dropout_probability=0.0))
    sim = _sim(sensors=sensors, start=StartPose(x_m=1.25, y_m=0.5, depth_m=1.5))
    r = sim.ping1d()  # 0.33 m to the wall: inside the 0.5 m blind zone
    assert not r.valid
    assert r.distance_m == 0.0


@pytest.mark.parametrize(("dist", "angle"), [(0.65, 180.0), (0.65, 148.0), (1.2, 164.0)])
def test_ping360_profile_detects_wall_at_true_range(dist: float, angle: float) -> None:
    # Sonar at body (0.1, 0, 0.17): heading north along wall 4 at dist.
    sim = _sim(start=StartPose(x_m=1.0, y_m=dist, depth_m=1.5))
    head = sim.ping360_head_angle(angle)
    got = []
    for _ in range(20):
        prof = sim.ping360(
            head, sample_period_ticks=TICKS, number_of_samples=SAMPLES, gain_setting=1
        )
        assert prof.dtype == np.uint8
        assert prof.shape == (SAMPLES,)
        det = detect_first_return(prof, SPACING)
        assert det is not None
        got.append(det.range_m)
    beam = math.radians(180.0 - sim.config.sensors.ping360.beam_width_h_deg * 0.8 - angle)
    true_centre = dist / math.cos(math.radians(180.0 - angle))
    nearest_in_beam = dist / math.cos(max(beam, 0.0))
    # The leading edge comes from the nearest part of the 3° beam, within a sample or two.
    assert nearest_in_beam - 2 * SPACING <= np.mean(got) <= true_centre + SPACING


def test_ping360_gain_absorption_and_multipath() -> None:
    sim = _sim(start=StartPose(x_m=1.0, y_m=0.6, depth_m=1.5))
    head = sim.ping360_head_angle(180.0)

    def mean_profile(gain: int) -> np.ndarray:
        return np.asarray(
            np.mean(
                [
                    sim.ping360(
                        head,
                        sample_period_ticks=TICKS,
                        number_of_samples=SAMPLES,
                        gain_setting=gain,
                    )
                    for _ in range(30)
                ],
                axis=0,
            )
        )

    low, normal, high = (mean_profile(g) for g in (0, 1, 2))
    assert np.median(low) < np.median(normal) < np.median(high)
    wall = int(0.6 / SPACING)
    echo = normal[wall : wall + 6].max()
    floor = np.median(normal)
    # Second (wall-hull-wall) echo at twice the range, weaker than the first, above the floor.
    second = normal[2 * wall - 2 : 2 * wall + 8].max()
    assert floor + 10 < second < echo
    # A farther wall echoes weaker (spreading + absorption).
    sim.reset(StartPose(x_m=1.0, y_m=1.8, depth_m=1.5))
    far = mean_profile(1)
    # Wall 4 at 1.8 m seen by the same beam.
    iw = int(1.8 / SPACING)
    assert far[iw : iw + 6].max() < echo - 10


def test_ping360_head_angle_convention() -> None:
    sim = _sim()
    assert sim.ping360_head_angle(90.0) == 0  # bow: head angle 0 on an upright mount
    assert sim.ping360_head_angle(180.0) == 300  # port = 270° clockwise = 300 gradians
    assert sim.ping360_head_angle(148.0) == 336


def test_ping360_rejects_out_of_range_parameters() -> None:
    sim = _sim()
    with pytest.raises(ValueError, match="angle_grad"):
        sim.ping360(400, sample_period_ticks=TICKS, number_of_samples=SAMPLES, gain_setting=1)
    with pytest.raises(ValueError, match="sample_period"):
        sim.ping360(0, sample_period_ticks=10, number_of_samples=SAMPLES, gain_setting=1)
    with pytest.raises(ValueError, match="gain"):
        sim.ping360(0, sample_period_ticks=TICKS, number_of_samples=SAMPLES, gain_setting=3)


def test_truth_labels_wall_and_corner() -> None:
    sim = _sim(start=StartPose(x_m=1.0, y_m=0.65, depth_m=1.0, yaw_deg=0.0))
    t = sim.truth()
    assert (t.followed_wall, t.label, t.nearest_wall) == (4, 0, 4)
    assert t.wall_distance_m == pytest.approx(0.65)
    # 0.3 m from wall 1 ahead: the 148° beam meets wall 1 -> corner.
    sim.reset(StartPose(x_m=2.5 - 0.1 - 0.3, y_m=0.65, depth_m=1.0, yaw_deg=0.0))
    t = sim.truth()
    assert (t.followed_wall, t.label) == (4, 1)


@pytest.mark.parametrize("head", [0, 50, 100, 150, 200, 250, 300, 350])
def test_ping360_full_turn_geometry(head: int) -> None:
    # Vehicle at the tank centre heading 30°: every head angle must see the wall the hand
    # calculation predicts, from the sonar's mount point.
    sim = _sim(start=StartPose(x_m=1.25, y_m=1.25, depth_m=1.5, yaw_deg=30.0))
    yaw = math.radians(30.0)
    sx = 1.25 + 0.1 * math.cos(yaw)
    sy = 1.25 + 0.1 * math.sin(yaw)
    bearing = yaw + math.radians(0.9 * head)
    dx, dy = math.cos(bearing), math.sin(bearing)
    tx = (2.5 - sx) / dx if dx > 0 else -sx / dx
    ty = (2.5 - sy) / dy if dy > 0 else -sy / dy
    expected = min(tx, ty)
    prof = sim.ping360(head, sample_period_ticks=TICKS, number_of_samples=SAMPLES, gain_setting=1)
    det = detect_first_return(prof, SPACING)
    assert det is not None
    # Oblique walls return first from the beam edge: allow the 3° beam's spread.
    assert det.range_m == pytest.approx(expected, rel=0.05)
    assert det.range_m <= expected + SPACING


def test_ping360_sees_obstacle_before_wall() -> None:
    tank = TankConfig(obstacles=(BoxObstacle(center_m=(1.25, 0.3, 1.75), size_m=(0.3, 0.1, 3.5)),))
    sim = _sim(tank=tank, start=StartPose(x_m=1.15, y_m=1.25, depth_m=1.5))
    head = sim.ping360_head_angle(180.0)  # to port (west): box face at y = 0.35
    det = detect_first_return(
        sim.ping360(head, sample_period_ticks=TICKS, number_of_samples=SAMPLES, gain_setting=1),
        SPACING,
    )
    assert det is not None
    assert det.range_m == pytest.approx(1.25 - 0.35, abs=0.02)


def test_ping360_timing_formulas_match_the_notes() -> None:
    from rovapp.sim.sensor_models import (
        ping360_range_m,
        ping360_reply_time_s,
        ping360_transmit_duration_us,
    )

    # rov-domain.md §3.3: c = 1500, N = 1200: 80 ticks -> 1.8 m; 2222 ticks -> ~50 m, tx 267 µs.
    assert ping360_range_m(80, 1200, 1500.0) == pytest.approx(1.8)
    assert ping360_range_m(2222, 1200, 1500.0) == pytest.approx(50.0, abs=0.01)
    assert ping360_transmit_duration_us(2222, 1200, 1500.0) == pytest.approx(266.6, abs=0.2)
    # Serial transfer dominates at 115200 baud: 422 bytes · 10 bits ≈ 36.6 ms.
    t = ping360_reply_time_s(400, 400, step_grad=9, baud=115200)
    assert t == pytest.approx(0.0135 + 0.004 + 0.0005 + 4220 / 115200)
