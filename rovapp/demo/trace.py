"""What a demo run records for evaluation: ground truth beside what the app believed.

The :class:`TraceSampler` is a service on the shared clock. It reads the simulator's ground
truth (never visible to the app) and the app's own topics (mission status, contour class, sonar
scan) at a fixed rate, and on every new contour classification, into a :class:`Trace`.
"""

from __future__ import annotations

import asyncio
import math
from dataclasses import dataclass, field

from rovapp.bus import Bus
from rovapp.clock import Clock
from rovapp.messages import Topics
from rovapp.mission import MISSION_STATUS, Phase
from rovapp.sim.engine import Simulation

__all__ = ["Classification", "Trace", "TraceSample", "TraceSampler"]


@dataclass(frozen=True, slots=True)
class TraceSample:
    """One fixed-rate sample: truth and mission state at time ``t``."""

    t: float
    x: float
    y: float
    z: float  # truth depth of the Bar30 (the depth the mission commands)
    yaw_deg: float
    followed_wall: int
    truth_label: int
    wall_distance_m: float  # truth: Ping1D transducer to the followed wall
    phase: str
    wall: int
    depth_ref_m: float
    target_wall_distance_m: float
    circuits_completed: int
    corners_detected: int
    corners_forced: int
    ranges_m: tuple[float, ...]


@dataclass(frozen=True, slots=True)
class Classification:
    """One on-board classification against the truth label at the time of the scan."""

    t: float
    predicted: int
    truth: int
    phase: str


@dataclass
class Trace:
    """Everything a demo run recorded."""

    samples: list[TraceSample] = field(default_factory=list)
    classifications: list[Classification] = field(default_factory=list)
    angles_deg: tuple[float, ...] = ()


class TraceSampler:
    """Samples truth and app state every ``period`` seconds of the shared clock.

    Args:
        sim: the simulation (ground truth source).
        bus: the app's bus.
        clock: the shared virtual clock.
        period: sampling period, s.
    """

    name = "trace"

    def __init__(self, sim: Simulation, bus: Bus, clock: Clock, period: float = 0.1) -> None:
        self.sim, self.bus, self.clock, self.period = sim, bus, clock, period
        self.trace = Trace()
        self._status = bus.latest(MISSION_STATUS, "demo.trace")
        self._contour = bus.queue(Topics.CONTOUR, "demo.trace", maxsize=256)
        self._sonar = bus.latest(Topics.SONAR, "demo.trace")

    def _edge_distance(self, x: float, y: float, yaw: float, wall: int) -> float:
        # The edge behaviour holds d_w on the Ping1D's distance (the paper's d_c), so the error
        # is measured at the Ping1D transducer, not at the body origin or the sonar head.
        mx, my, _ = self.sim.config.sensors.ping1d.position_m
        px = x + mx * math.cos(yaw) - my * math.sin(yaw)
        py = y + mx * math.sin(yaw) + my * math.cos(yaw)
        tank = self.sim.config.tank
        return {1: tank.length_x_m - px, 2: tank.width_y_m - py, 3: px, 4: py}.get(wall, math.nan)

    def _sample(self) -> None:
        truth = self.sim.truth()
        status = self._status.peek()
        scan = self._sonar.peek()
        if scan is not None and not self.trace.angles_deg:
            self.trace.angles_deg = scan.angles_deg
        x, y, z = truth.position
        # Depth is what the depth behaviour controls: the Bar30's, not the body origin's.
        z += self.sim.config.sensors.bar30.position_m[2]
        self.trace.samples.append(
            TraceSample(
                t=self.clock.now(),
                x=x,
                y=y,
                z=z,
                yaw_deg=math.degrees(truth.attitude[2]) % 360.0,
                followed_wall=truth.followed_wall,
                truth_label=truth.label,
                wall_distance_m=self._edge_distance(x, y, truth.attitude[2], truth.followed_wall),
                phase=str(status.phase) if status else "",
                wall=status.wall if status else 0,
                depth_ref_m=status.depth_ref_m if status else math.nan,
                target_wall_distance_m=(
                    status.wall_distance_m
                    if status and status.wall_distance_m is not None
                    else math.nan
                ),
                circuits_completed=status.circuits_completed if status else 0,
                corners_detected=status.corners_detected if status else 0,
                corners_forced=status.corners_forced if status else 0,
                ranges_m=scan.ranges_m if scan else (),
            )
        )

    def _classifications(self) -> None:
        status = self._status.peek()
        while (msg := self._contour.poll()) is not None:
            self.trace.classifications.append(
                Classification(
                    msg.stamp,
                    msg.label,
                    self.sim.truth().label,
                    str(status.phase) if status else str(Phase.SCAN),
                )
            )

    async def run(self, ready: asyncio.Event) -> None:
        """Sample until cancelled."""
        ready.set()
        next_t = self.clock.now()
        while True:
            self._classifications()
            self._sample()
            next_t += self.period
            await self.clock.sleep_until(next_t)
