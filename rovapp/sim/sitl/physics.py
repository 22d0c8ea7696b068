"""rovapp's vehicle as the firmware's physics: one servo frame in, one state line out.

:class:`JsonPhysics` is the protocol core of the JSON backend and does no I/O: the firmware's
servo outputs 1-6 drive the simulated thrusters, the physics advances by the step the frame
asks for, and the answer is what the firmware's sensors need: IMU (body rates and specific
force), NED position and velocity, attitude. The firmware derives its compass, barometer
(water pressure for ArduSub) and GPS from those, so its own EKF sees rovapp's vehicle; the Ping
devices stay rovapp's (:class:`~rovapp.sim.runner.SimRunner`) on the same world.
"""

from __future__ import annotations

import math

from rovapp.sim.engine import Simulation
from rovapp.sim.sitl.protocol import FrameKind, FrameTracker, ServoFrame, encode_state

__all__ = ["MOTORS", "JsonPhysics"]

#: Servo outputs that drive the BlueROV2's six thrusters (ArduSub vectored frame, 1-based 1-6).
MOTORS = 6


class JsonPhysics:
    """Steps a :class:`Simulation` for each servo frame and builds the firmware's answer.

    The physics time the firmware sees starts at 0 with its first frame and again after a
    restart (a ``frame_count`` that went back): the vehicle is then put back at the
    configured start pose at rest, as a fresh simulator would be.

    Args:
        sim: the simulated vehicle and world (its native step is the smallest step taken).

    Attributes:
        tracker: frame counters (gaps, repeats, restarts).
        steps: physics steps taken since construction.
    """

    def __init__(self, sim: Simulation) -> None:
        self.sim = sim
        self.tracker = FrameTracker()
        self.steps = 0
        self._reply: bytes | None = None
        self._velocity_ned = (0.0, 0.0, 0.0)
        self._gravity = sim.config.tank.gravity_m_s2

    def steps_for(self, frame_rate: int) -> int:
        """Physics steps one frame at ``frame_rate`` Hz covers (at least one native step)."""
        return max(1, round(1.0 / (frame_rate * self.sim.physics_dt)))

    def handle(self, frame: ServoFrame) -> float:
        """Apply ``frame`` and advance the physics; returns the time stepped, s.

        A repeated frame (the firmware got no answer in time) steps nothing and returns 0;
        :meth:`reply` is then the answer already sent.
        """
        kind = self.tracker.classify(frame.frame_count)
        if kind is FrameKind.REPEAT and self._reply is not None:
            return 0.0
        if kind is FrameKind.RESTART:
            self.sim.reset(self.sim.config.start)
            self._velocity_ned = (0.0, 0.0, 0.0)
        # 0 (an output nothing drives, e.g. disarmed) is "no signal": the ESC stays neutral
        self.sim.set_motor_pwm([float(p) for p in frame.pwm[:MOTORS]])
        n = self.steps_for(frame.frame_rate)
        self.sim.step(n)
        self.steps += n
        dt = n * self.sim.physics_dt
        self._reply = self._state_line(dt)
        return dt

    def reply(self) -> bytes:
        """The state line answering the last frame.

        Raises:
            RuntimeError: no frame was handled yet.
        """
        if self._reply is None:
            raise RuntimeError("no servo frame handled yet")
        return self._reply

    def _state_line(self, dt: float) -> bytes:
        state = self.sim.state
        m = self.sim.rotation
        u, v, w = state.velocity
        vel = (
            m[0] * u + m[1] * v + m[2] * w,
            m[3] * u + m[4] * v + m[5] * w,
            m[6] * u + m[7] * v + m[8] * w,
        )
        prev, self._velocity_ned = self._velocity_ned, vel
        # specific force = R^T (a - g): what an accelerometer reads, (0, 0, -g) level at rest
        g = self._gravity
        ax = (vel[0] - prev[0]) / dt
        ay = (vel[1] - prev[1]) / dt
        az = (vel[2] - prev[2]) / dt - g
        accel = (
            m[0] * ax + m[3] * ay + m[6] * az,
            m[1] * ax + m[4] * ay + m[7] * az,
            m[2] * ax + m[5] * ay + m[8] * az,
        )
        roll, pitch, yaw = state.attitude
        return encode_state(
            state.t,
            state.rates,
            accel,
            state.position,
            vel,
            (roll, pitch, math.remainder(yaw, 2.0 * math.pi)),
        )
