"""Tank geometry, ray casting and collisions (stop, count, no tunnelling)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rovapp.sim import SimConfig, Simulation, StartPose
from rovapp.sim.config import BoxObstacle, CylinderObstacle, TankConfig
from rovapp.sim.dynamics import BodyState
from rovapp.sim.world import FLOOR, SURFACE, World

FORWARD = [1400, 1400, 1600, 1600, 1500, 1500]


def test_ray_cast_distances_and_surfaces() -> None:
    world = World(TankConfig(), (0.2, 0.15, 0.1))
    dirs = np.array(
        [
            [1.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
            [-1.0, 0.0, 0.0],
            [0.0, -1.0, 0.0],
            [0.0, 0.0, 1.0],
            [0.0, 0.0, -1.0],
            [math.cos(math.radians(30)), -math.sin(math.radians(30)), 0.0],
        ]
    )
    hits = world.cast((1.0, 0.5, 1.0), dirs)
    assert hits.distance == pytest.approx([1.5, 2.0, 1.0, 0.5, 2.5, 1.0, 0.5 / 0.5])
    assert list(hits.surface) == [1, 2, 3, 4, FLOOR, SURFACE, 4]
    assert hits.cos_incidence[6] == pytest.approx(0.5)


def test_ray_cast_sees_obstacles_first() -> None:
    tank = TankConfig(
        obstacles=(
            BoxObstacle(center_m=(2.0, 0.5, 1.0), size_m=(0.2, 0.2, 0.2)),
            CylinderObstacle(center_xy_m=(1.0, 1.5), radius_m=0.1, z_top_m=0.5, z_bottom_m=3.5),
        )
    )
    world = World(tank, (0.2, 0.15, 0.1))
    hits = world.cast((1.0, 0.5, 1.0), np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]))
    assert hits.distance == pytest.approx([0.9, 0.9])
    assert list(hits.surface) == [7, 8]


def test_sensor_above_water_sees_nothing() -> None:
    world = World(TankConfig(), (0.2, 0.15, 0.1))
    hits = world.cast((1.0, 1.0, -0.05), np.array([[1.0, 0.0, 0.0]]))
    assert math.isinf(hits.distance[0])


def test_wall_collision_stops_vehicle_and_counts_once() -> None:
    sim = Simulation(SimConfig(start=StartPose(x_m=1.0, y_m=1.25, depth_m=1.5)))
    sim.set_motor_pwm(FORWARD)
    sim.step(int(15.0 / sim.physics_dt))
    st = sim.state
    half_length = 0.457 / 2
    assert st.position[0] <= 2.5 - half_length + 1e-9
    assert st.position[0] > 2.5 - half_length - 0.03  # pressed against wall 1
    assert abs(st.velocity[0]) < 0.02
    assert st.collisions == 1
    # Backing off and driving in again is a second contact.
    sim.set_motor_pwm([1600, 1600, 1400, 1400, 1500, 1500])
    sim.step(int(1.2 / sim.physics_dt))
    assert sim.state.position[0] < 2.5 - half_length - 0.1
    sim.set_motor_pwm(FORWARD)
    sim.step(int(8.0 / sim.physics_dt))
    assert sim.state.collisions == 2


def test_floor_collision() -> None:
    sim = Simulation(SimConfig(start=StartPose(x_m=1.25, y_m=1.25, depth_m=3.0)))
    sim.set_motor_pwm([1500, 1500, 1500, 1500, 1700, 1700])  # push down
    sim.step(int(10.0 / sim.physics_dt))
    assert sim.state.position[2] <= 3.5 - 0.254 / 2 + 1e-9
    assert abs(sim.state.velocity[2]) < 0.02
    assert sim.state.collisions == 1


def test_positive_vehicle_floats_at_surface_without_collision() -> None:
    sim = Simulation(SimConfig(start=StartPose(x_m=1.25, y_m=1.25, depth_m=0.5)))
    sim.step(int(30.0 / sim.physics_dt))
    z = sim.state.position[2]
    assert -0.127 < z < 0.127  # partly out of the water, floating
    assert abs(sim.state.velocity[2]) < 0.01
    assert sim.state.collisions == 0


def test_no_tunnelling_through_thin_box_at_any_step_size() -> None:
    world = World(
        TankConfig(obstacles=(BoxObstacle(center_m=(1.25, 1.25, 1.0), size_m=(0.01, 2.0, 2.0)),)),
        (0.01, 0.01, 0.01),
    )
    s = BodyState(0.5, 1.25, 1.0)
    s.u = 5.0
    prev = (s.x, s.y, s.z)
    s.x = 2.0  # one huge step straight through the 1 cm plate
    new = world.collide(s, prev, 0.0)
    assert new == 1
    assert s.x < 1.25 - 0.005 - 0.01 + 1e-6
    assert s.u == pytest.approx(0.0)


def test_no_tunnelling_through_cylinder() -> None:
    world = World(
        TankConfig(
            obstacles=(
                CylinderObstacle(
                    center_xy_m=(1.25, 1.25), radius_m=0.02, z_top_m=0, z_bottom_m=3.5
                ),
            )
        ),
        (0.05, 0.05, 0.05),
    )
    s = BodyState(0.5, 1.25, 1.0)
    s.u = 3.0
    prev = (s.x, s.y, s.z)
    s.x = 2.0
    assert world.collide(s, prev, 0.0) == 1
    assert s.x < 1.25


def test_simulated_vehicle_stopped_by_obstacle() -> None:
    cfg = SimConfig(
        tank=TankConfig(
            obstacles=(BoxObstacle(center_m=(1.8, 1.25, 1.75), size_m=(0.05, 0.6, 3.5)),)
        ),
        start=StartPose(x_m=0.8, y_m=1.25, depth_m=1.5),
        physics_rate_hz=20.0,
    )
    sim = Simulation(cfg)
    sim.set_motor_pwm([1100, 1100, 1900, 1900, 1500, 1500])
    sim.step(200)
    assert sim.state.position[0] < 1.8 - 0.025 - 0.457 / 2 + 1e-6
    assert sim.state.collisions >= 1


def test_rotated_vehicle_uses_its_oriented_extent() -> None:
    # Heading 45° into the north-east corner region: the box's extent along x is
    # hx·cos45 + hy·sin45.
    sim = Simulation(SimConfig(start=StartPose(x_m=1.8, y_m=1.0, depth_m=1.5, yaw_deg=45.0)))
    sim.set_motor_pwm(FORWARD)
    sim.step(int(8.0 / sim.physics_dt))
    st = sim.state
    yaw = st.attitude[2]
    hx, hy = 0.457 / 2, 0.338 / 2
    ex = hx * abs(math.cos(yaw)) + hy * abs(math.sin(yaw))
    assert st.position[0] == pytest.approx(2.5 - ex, abs=0.03)
    assert st.collisions >= 1


def test_yaw_wraps_while_spinning() -> None:
    sim = Simulation(SimConfig(start=StartPose(depth_m=1.5)))
    sim.set_motor_pwm([1600, 1400, 1400, 1600, 1500, 1500])
    seen = []
    for _ in range(100):
        sim.step(10)
        seen.append(sim.state.attitude[2])
    assert all(-math.pi < y <= math.pi for y in seen)
    assert max(seen) > 3.0
    assert min(seen) < -3.0
