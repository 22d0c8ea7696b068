"""Lockstep harness: the simulator's sensor models on the bus, the fused command on its motors.

Small on purpose: no MAVLink and no drivers, just what the navigation stack consumes and
produces. Sensor messages are built from :class:`rovapp.sim.engine.Simulation`'s own models
(Ping1D, Ping360 echo profiles through the sensors room's wall detector, compass, Bar30) at
their rates; the fused command goes through ArduSub's vectored mixer (MANUAL mode: no
stabilisation) to the six thrusters. Time is one :class:`VirtualClock` shared with the loop.
"""

from __future__ import annotations

import asyncio
import math
from collections.abc import Callable
from dataclasses import dataclass, field

from rovapp.bus import Bus
from rovapp.clock import VirtualClock
from rovapp.config import DEFAULT_CONTROL_TRIGGER, parse_config
from rovapp.control import ControlLoop, NavigationConfig
from rovapp.messages import (
    DepthReading,
    FusedCommand,
    HeadingReading,
    RangeReading,
    SonarScan,
    Topics,
)
from rovapp.sensors.sonar_detector import DetectorConfig, detect_wall, sample_period_for_range
from rovapp.sim.autopilot.constants import Mode
from rovapp.sim.autopilot.control import Axes, Estimate, ModeController
from rovapp.sim.autopilot.mixer import mix
from rovapp.sim.config import SimConfig, StartPose
from rovapp.sim.engine import Simulation

SECTOR = (180.0, 172.0, 164.0, 156.0, 148.0)
SONAR_RANGE_M = 4.0
SONAR_SAMPLES = 400


@dataclass
class Rates:
    ping1d_hz: float = 10.0
    sonar_hz: float = 4.0  # one 5-angle sector sweep
    compass_hz: float = 20.0
    depth_hz: float = 20.0


@dataclass
class Trace:
    t: list[float] = field(default_factory=list)
    x: list[float] = field(default_factory=list)
    y: list[float] = field(default_factory=list)
    z: list[float] = field(default_factory=list)
    yaw_deg: list[float] = field(default_factory=list)
    wall_distance: list[float] = field(default_factory=list)
    phase: list[str] = field(default_factory=list)
    wall: list[int] = field(default_factory=list)
    depth_ref: list[float] = field(default_factory=list)


class SimSensors:
    """Publishes the simulator's sensor readings on the bus at their rates."""

    def __init__(self, sim: Simulation, bus: Bus, rates: Rates | None = None) -> None:
        self.sim = sim
        self.bus = bus
        self.rates = rates or Rates()
        self._next = {"ping1d": 0.0, "sonar": 0.0, "compass": 0.0, "depth": 0.0}
        self._ticks = sample_period_for_range(SONAR_RANGE_M, SONAR_SAMPLES, 1500.0)
        self._detector = DetectorConfig()
        self._heads = {a: sim.ping360_head_angle(a) for a in SECTOR}
        tank = sim.config.tank
        self._p0 = tank.atmospheric_pressure_pa
        self._rho_g = tank.water_density_kg_m3 * tank.gravity_m_s2

    def _due(self, name: str, now: float, rate: float) -> bool:
        if now + 1e-9 < self._next[name]:
            return False
        self._next[name] = now + 1.0 / rate
        return True

    def publish_due(self, now: float) -> None:
        sim, bus, r = self.sim, self.bus, self.rates
        if self._due("compass", now, r.compass_hz):
            bus.publish(Topics.HEADING, HeadingReading(now, sim.compass(), "sim"))
        if self._due("depth", now, r.depth_hz):
            b = sim.bar30()
            depth = (b.pressure_pa - self._p0) / self._rho_g
            bus.publish(
                Topics.DEPTH, DepthReading(now, depth, b.pressure_pa, b.temperature_c, "sim")
            )
        if self._due("ping1d", now, r.ping1d_hz):
            p = sim.ping1d()
            conf = p.confidence / 100.0 if p.valid else 0.0
            bus.publish(Topics.PING1D, RangeReading(now, p.distance_m, conf, "sim"))
        if self._due("sonar", now, r.sonar_hz):
            ranges, confs = [], []
            for a in SECTOR:
                profile = sim.ping360(
                    self._heads[a],
                    sample_period_ticks=self._ticks,
                    number_of_samples=SONAR_SAMPLES,
                    gain_setting=1,
                )
                det = detect_wall(profile.tobytes(), self._ticks, 1500.0, self._detector)
                ranges.append(det.range_m)
                confs.append(det.confidence)
            bus.publish(Topics.SONAR, SonarScan(now, SECTOR, tuple(ranges), tuple(confs), "sim"))


class Autopilot:
    """The fused command as RC sticks through the emulator's mode controller and mixer.

    ``ALT_HOLD`` (default) is what the output stage drives: yaw stick = yaw rate, throttle =
    climb rate with depth hold at neutral, forward/lateral = thrust. ``MANUAL`` passes the
    sticks straight to the mixer.
    """

    def __init__(self, sim: Simulation, mode: int = Mode.ALT_HOLD) -> None:
        self.sim = sim
        self.mode = mode
        self.controller = ModeController()

    def _estimate(self) -> Estimate:
        st = self.sim.state
        roll, pitch, yaw = st.attitude
        u, v, w = st.velocity
        w_down = (
            -math.sin(pitch) * u
            + math.sin(roll) * math.cos(pitch) * v
            + math.cos(roll) * math.cos(pitch) * w
        )
        return Estimate(roll, pitch, yaw, *st.rates, alt=-st.position[2], climb=-w_down)

    def apply(self, cmd: FusedCommand | None, dt: float) -> None:
        """Throttle > 0 is up for ArduSub; our heave > 0 is down."""
        if cmd is None:
            cmd = FusedCommand(0.0)
        sticks = Axes(0.0, 0.0, cmd.yaw, -cmd.heave, cmd.surge, cmd.sway)
        out = self.controller.update(self.mode, sticks, self._estimate(), dt)
        self.sim.set_motor_pwm(
            mix(out.roll, out.pitch, out.yaw, out.throttle, out.forward, out.lateral)
        )


def build(
    start: StartPose,
    *,
    seed: int = 1,
    navigation: NavigationConfig | None = None,
    behaviours: dict[str, dict[str, object]] | None = None,
    sim_config: SimConfig | None = None,
    trigger: tuple[str, ...] = DEFAULT_CONTROL_TRIGGER,
) -> tuple[Simulation, Bus, VirtualClock, ControlLoop]:
    base = sim_config or SimConfig()
    sim = Simulation(base.model_copy(update={"seed": seed, "start": start}))
    clock = VirtualClock()
    bus = Bus(clock)
    tables = behaviours or {"heading": {}, "depth": {}, "edge": {}, "cruise": {}, "contour": {}}
    loaded = parse_config({"behaviours": tables}, "<test>")
    # The app's loop: a cycle on every sensor reading, at least every 50 ms.
    loop = ControlLoop.from_config(
        navigation or NavigationConfig(), loaded.behaviours, bus=bus, clock=clock, trigger=trigger
    )
    return sim, bus, clock, loop


async def run(
    sim: Simulation,
    bus: Bus,
    clock: VirtualClock,
    loop: ControlLoop,
    duration_s: float,
    mode: int = Mode.ALT_HOLD,
    until: Callable[[ControlLoop], bool] | None = None,
) -> Trace:
    sensors = SimSensors(sim, bus)
    autopilot = Autopilot(sim, mode)
    fused = bus.latest(Topics.FUSED, "sim")
    trace = Trace()
    ready = asyncio.Event()
    await loop.prepare()  # load the model before time starts: a deterministic first cycle
    task = asyncio.create_task(loop.run(ready), name="test.control")
    try:
        k = 0
        while clock.now() < duration_s and not task.done():
            sensors.publish_due(clock.now())
            autopilot.apply(fused.peek(), sim.physics_dt)
            sim.step(1)
            await clock.advance(sim.physics_dt)
            if k % 10 == 0:
                s = sim.state
                trace.t.append(s.t)
                trace.x.append(s.position[0])
                trace.y.append(s.position[1])
                trace.z.append(s.position[2])
                trace.yaw_deg.append(math.degrees(s.attitude[2]))
                trace.wall_distance.append(sim.truth().wall_distance_m)
                trace.phase.append(loop.mission.phase.value)
                trace.wall.append(loop.mission.status(s.t).wall)
                trace.depth_ref.append(loop.mission.depth_ref_m)
                if until is not None and until(loop):
                    break
            k += 1
    finally:
        task.cancel()
        await asyncio.gather(task, return_exceptions=True)
    return trace
