"""The simulation: vehicle physics at a fixed native step plus on-demand sensor readings.

:class:`Simulation` owns no clock and does no I/O. Whoever drives it (the lockstep runner on
the shared :class:`rovapp.clock.VirtualClock`, the real-time ``rovapp sim`` process, the data-set
generator, the tests) calls :meth:`Simulation.step` to advance physics and asks the sensor
methods for readings at the sensors' own rates. Each sensor has its own random stream spawned
from ``config.seed``, so the readings of one sensor do not change when another sensor is read
more or less often, and a run is reproducible for a seed and a call sequence.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from rovapp.sim.battery import Battery, BatteryStatus
from rovapp.sim.config import SimConfig, StartPose
from rovapp.sim.dynamics import BodyState, Dynamics
from rovapp.sim.sensor_models import (
    Bar30Model,
    CompassModel,
    Ping1DModel,
    Ping360Model,
    sensor_origin,
)
from rovapp.sim.state import Bar30Reading, GroundTruth, Ping1DReading, VehicleState
from rovapp.sim.thrusters import ThrusterBank
from rovapp.sim.world import World

__all__ = ["Simulation"]

#: Voltage change that rebuilds the thrust curve (10 mV: well under the chart's resolution).
_REVOLT_V = 0.01
# Appending keeps the earlier streams' seeds: SeedSequence children depend on their index only.
_STREAMS = ("ping1d", "ping360", "compass", "bar30", "spare", "ping1d_forward")


class Simulation:
    """The simulated BlueROV2 in its tank.

    Args:
        config: the full simulator configuration.

    Attributes:
        config: the configuration the simulation was built from.
        physics_dt: native fixed physics step in seconds (1 / ``physics_rate_hz``).
    """

    def __init__(self, config: SimConfig) -> None:
        self.config = config
        self.physics_dt = 1.0 / config.physics_rate_hz
        tank, veh = config.tank, config.vehicle
        self.world = World(tank, (veh.size_m[0] / 2, veh.size_m[1] / 2, veh.size_m[2] / 2))
        self.dynamics = Dynamics(veh, tank.water_density_kg_m3, tank.gravity_m_s2)
        th = veh.thrusters
        self.thrusters = ThrusterBank(
            veh.battery_voltage_v,
            th.time_constant_s,
            th.reversed_motors,
            (th.pwm_min_us, th.pwm_max_us),
        )
        self.battery = Battery(config.battery, veh.battery_voltage_v)
        # constant: nothing to step (the paper's runs stay bit-identical and as fast)
        self._drains = config.battery.model != "constant"
        if self._drains:
            self.thrusters.voltage_v = self.battery.voltage_v
        seeds = np.random.SeedSequence(config.seed).spawn(len(_STREAMS))
        rngs = {name: np.random.default_rng(s) for name, s in zip(_STREAMS, seeds, strict=True)}
        sen = config.sensors
        self._ping1d = Ping1DModel(sen.ping1d, rngs["ping1d"])
        self._ping1d_forward = (
            Ping1DModel(sen.ping1d_forward, rngs["ping1d_forward"])
            if sen.ping1d_forward.enabled
            else None
        )
        self._ping360 = Ping360Model(
            sen.ping360, tank.sound_speed_m_s, tank.wall_reflectivity, rngs["ping360"]
        )
        self._compass = CompassModel(sen.compass, rngs["compass"])
        self._bar30 = Bar30Model(
            sen.bar30,
            tank.atmospheric_pressure_pa,
            tank.water_density_kg_m3,
            tank.gravity_m_s2,
            tank.water_temperature_c,
            rngs["bar30"],
        )
        # Per-step friction factor scaled so the sliding decay does not depend on the rate.
        self._friction = 1.0 - (1.0 - tank.wall_friction) ** (self.physics_dt * 100.0)
        self._body = BodyState()
        self._t = 0.0
        self._steps = 0
        self._collisions = 0
        self._state_cache: VehicleState | None = None
        self.reset(config.start)

    # ----------------------------------------------------------------- actuation / time
    @property
    def battery_voltage(self) -> float:
        """Battery voltage in volts (the thrust curve follows it)."""
        return self.thrusters.voltage_v

    @battery_voltage.setter
    def battery_voltage(self, value: float) -> None:
        self.thrusters.voltage_v = float(value)

    def battery_status(self) -> BatteryStatus:
        """What the autopilot's power sense module reads (``[sim.battery]``)."""
        status = self.battery.status()
        if not self._drains:  # constant: the voltage the thrusters get (a test may have set it)
            status = dataclasses.replace(status, voltage_v=self.thrusters.voltage_v)
        return status

    def set_motor_pwm(self, pwm: Sequence[float]) -> None:
        """Command the six ESCs.

        Args:
            pwm: six PWM values in µs, ArduSub vectored-frame motor order 1..6; clamped to the
                configured ESC range. Values outside 800..2200 (e.g. 0 on a disarmed output)
                mean "no signal" and are treated as neutral, as an ESC would.

        Raises:
            ValueError: if not exactly six values are given.
        """
        if len(pwm) != 6:
            msg = f"expected 6 motor PWM values, got {len(pwm)}"
            raise ValueError(msg)
        self.thrusters.set_pwm([p if 800.0 <= p <= 2200.0 else 1500.0 for p in pwm])

    @property
    def motor_pwm(self) -> tuple[float, ...]:
        """The six PWM values currently applied (after clamping), µs."""
        return self.thrusters.pwm

    def step(self, n: int = 1) -> None:
        """Advance the physics by ``n`` native steps of :attr:`physics_dt`."""
        dt = self.physics_dt
        body, dyn, thr, world = self._body, self.dynamics, self.thrusters, self.world
        fric = self._friction
        for _ in range(n):
            if self._drains:
                volts = self.battery.step(dt, thr.pwm)
                if abs(volts - thr.voltage_v) >= _REVOLT_V:  # a new thrust curve only when it moved
                    thr.voltage_v = volts
            tau = thr.update(dt)
            prev = (body.x, body.y, body.z)
            dyn.step(body, tau, dt)
            u, v, w = body.u, body.v, body.w
            self._collisions += world.collide(body, prev, fric)
            if body.u != u or body.v != v or body.w != w:
                dyn.apply_contact(body, body.u - u, body.v - v, body.w - w)
        self._steps += n
        self._t = self._steps * dt  # no accumulated rounding error over long runs
        self._state_cache = None

    def reset(self, pose: StartPose) -> None:
        """Put the vehicle at ``pose`` at rest, thrusters neutral, time and collisions zero.

        The sensors' random streams continue (they are not re-seeded): build a new
        :class:`Simulation` to replay a run exactly.
        """
        self._body = BodyState(
            pose.x_m,
            pose.y_m,
            pose.depth_m,
            math.radians(pose.roll_deg),
            math.radians(pose.pitch_deg),
            math.remainder(math.radians(pose.yaw_deg), 2.0 * math.pi),
        )
        self.thrusters.reset()
        self.world.reset_contacts()
        # Resolve a start pose that overlaps a wall without counting it as a collision.
        self.world.collide(self._body, (pose.x_m, pose.y_m, pose.depth_m), 0.0)
        self._t = 0.0
        self._steps = 0
        self._collisions = 0
        self._state_cache = None

    @property
    def rotation(self) -> tuple[float, ...]:
        """The body→tank rotation matrix after the last step (row-major, 9 floats)."""
        return self._body.rot

    @property
    def state(self) -> VehicleState:
        """Snapshot of the vehicle state after the last step."""
        if self._state_cache is None:
            b = self._body
            self._state_cache = VehicleState(
                t=self._t,
                position=(b.x, b.y, b.z),
                attitude=(b.phi, b.theta, b.psi),
                velocity=(b.u, b.v, b.w),
                rates=(b.p, b.q, b.r),
                collisions=self._collisions,
            )
        return self._state_cache

    # ----------------------------------------------------------------- sensors
    def ping1d(self) -> Ping1DReading:
        """One Ping1D reading (distance along its beam, confidence, valid flag)."""
        b = self._body
        return self._ping1d.measure(self.world, (b.x, b.y, b.z), b.rot)

    @property
    def has_ping1d_forward(self) -> bool:
        """Whether the optional forward-looking Ping1D is simulated."""
        return self._ping1d_forward is not None

    def ping1d_forward(self) -> Ping1DReading:
        """One reading of the forward-looking Ping1D.

        Raises:
            RuntimeError: ``sensors.ping1d_forward.enabled`` is false.
        """
        if self._ping1d_forward is None:
            msg = "the forward Ping1D is not enabled (sim.sensors.ping1d_forward.enabled)"
            raise RuntimeError(msg)
        b = self._body
        return self._ping1d_forward.measure(self.world, (b.x, b.y, b.z), b.rot)

    def ping360(
        self,
        angle_grad: int,
        *,
        sample_period_ticks: int,
        number_of_samples: int,
        gain_setting: int,
        transmit_frequency_khz: int = 750,
        speed_of_sound: float = 1500.0,
    ) -> NDArray[np.uint8]:
        """One Ping360 echo-intensity profile, like the device's ``device_data.data``.

        Args:
            angle_grad: head angle in gradians 0..399 (400 per turn); see ``docs/simulator.md``
                for how it relates to the bow.
            sample_period_ticks: sample period in 25 ns ticks, 80..40000.
            number_of_samples: 200..1200.
            gain_setting: 0 low, 1 normal, 2 high.
            transmit_frequency_khz: 500..1000.
            speed_of_sound: the speed the host assumed (used, as the host does, to choose
                the transmit duration); the echo timing uses the tank's true speed.

        Returns:
            uint8 array of ``number_of_samples`` intensities, nearest first.

        Raises:
            ValueError: for a parameter outside the device's accepted range.
        """
        if not 0 <= angle_grad <= 399:
            msg = f"angle_grad must be 0..399, got {angle_grad}"
            raise ValueError(msg)
        if not 80 <= sample_period_ticks <= 40000:
            msg = f"sample_period_ticks must be 80..40000, got {sample_period_ticks}"
            raise ValueError(msg)
        if not 200 <= number_of_samples <= 1200:
            msg = f"number_of_samples must be 200..1200, got {number_of_samples}"
            raise ValueError(msg)
        if gain_setting not in (0, 1, 2):
            msg = f"gain_setting must be 0, 1 or 2, got {gain_setting}"
            raise ValueError(msg)
        if not 500 <= transmit_frequency_khz <= 1000:
            msg = f"transmit_frequency_khz must be 500..1000, got {transmit_frequency_khz}"
            raise ValueError(msg)
        if speed_of_sound <= 0.0:
            msg = f"speed_of_sound must be positive, got {speed_of_sound}"
            raise ValueError(msg)
        b = self._body
        return self._ping360.profile(
            self.world,
            (b.x, b.y, b.z),
            b.rot,
            angle_grad,
            sample_period_ticks,
            number_of_samples,
            gain_setting,
            float(transmit_frequency_khz),
            speed_of_sound,
        )

    def ping360_head_angle(self, sector_angle_deg: float) -> int:
        """Head angle (gradians) that points the beam at one of the paper's sector angles."""
        m = self._ping360
        return m.head_angle_for_bearing(m.bearing_for_sector_angle(sector_angle_deg))

    def compass(self) -> float:
        """Magnetic heading in degrees, [0, 360)."""
        return self._compass.measure(self._body.psi)

    def bar30(self) -> Bar30Reading:
        """Absolute pressure (Pa) and water temperature (°C)."""
        b = self._body
        return self._bar30.measure((b.x, b.y, b.z), b.rot)

    def truth(self) -> GroundTruth:
        """Ground truth for evaluation only (pose, walls, wall/corner label, wall distance)."""
        b = self._body
        pos = (b.x, b.y, b.z)
        m = self._ping360
        angles = self.config.sensors.ping360.sector_angles_deg
        perp = max(angles, key=lambda a: abs(a - 90.0))
        fwd = min(angles, key=lambda a: abs(a - 90.0))
        _, followed = m.centre_ray(self.world, pos, b.rot, m.bearing_for_sector_angle(perp))
        _, ahead = m.centre_ray(self.world, pos, b.rot, m.bearing_for_sector_angle(fwd))
        dists = self.world.wall_distances(b.x, b.y)
        nearest = 1 + min(range(4), key=lambda i: dists[i])
        label = int(1 <= followed <= 4 and 1 <= ahead <= 4 and ahead != followed)
        if 1 <= followed <= 4:
            sx, sy, _ = sensor_origin(pos, b.rot, self.config.sensors.ping360.position_m)
            wall_d = self.world.wall_distances(sx, sy)[followed - 1]
        else:
            wall_d = math.nan
        return GroundTruth(
            t=self._t,
            position=pos,
            attitude=(b.phi, b.theta, b.psi),
            nearest_wall=nearest,
            followed_wall=followed if 1 <= followed <= 4 else 0,
            label=label,
            wall_distance_m=wall_d,
        )
