"""What a demo run records for evaluation: ground truth beside what the app believed.

The :class:`TraceSampler` is a service on the shared clock. It reads the simulator's ground
truth (never visible to the app) and the app's own topics (mission status, contour class, sonar
scan, the behaviours' activations) at a fixed rate, and on every new contour classification,
into a :class:`Trace`. Every arbiter cycle (``Topics.ARBITER_DEBUG``) goes into the trace's
:class:`~rovapp.demo.behaviour_stats.BehaviourStats` as it is published.

A :class:`Trace` grows with the run (it is the evaluation record); for runs of hours, where only
summary figures matter, :class:`LatencyHistogram` keeps a distribution in constant memory.
"""

from __future__ import annotations

import asyncio
import math
from dataclasses import dataclass, field

from rovapp.bus import Bus
from rovapp.clock import Clock
from rovapp.demo.behaviour_stats import BehaviourStats
from rovapp.messages import Topics
from rovapp.mission import MISSION_STATUS, Phase
from rovapp.sim.engine import Simulation

__all__ = ["Classification", "LatencyHistogram", "Trace", "TraceSample", "TraceSampler"]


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
    #: (time, activation by behaviour) of the latest arbiter cycle at each sample (the plot's).
    activations: list[tuple[float, dict[str, float]]] = field(default_factory=list)
    #: Running sums over every arbiter cycle (the summary's behaviours and rules).
    behaviours: BehaviourStats = field(default_factory=BehaviourStats)


class LatencyHistogram:
    """Distribution of positive durations in constant memory: log-spaced bins.

    A soak adds tens of millions of control-cycle times; a list of them would itself be the
    memory growth being measured. Bins are ``resolution`` wide relatively, so a quantile is the
    upper edge of the bin holding that rank, at most ``resolution`` (relative) above the exact
    nearest-rank value, and clipped into the exact ``[min, max]``. Values below ``lo`` (zero
    included) share the first bin, values above ``hi`` the last.

    Args:
        lo: lower edge of the first regular bin (> 0), same unit as the values.
        hi: upper edge of the last regular bin (> ``lo``).
        resolution: relative bin width (> 0), e.g. 0.01 for 1 %.
    """

    __slots__ = ("_counts", "_log_lo", "_log_step", "count", "hi", "lo", "max", "min", "total")

    def __init__(self, lo: float = 1e-7, hi: float = 10.0, resolution: float = 0.01) -> None:
        if not (lo > 0.0 and hi > lo and resolution > 0.0):
            msg = f"need 0 < lo < hi and resolution > 0, got lo={lo}, hi={hi}, {resolution=}"
            raise ValueError(msg)
        self.lo, self.hi = lo, hi
        self._log_lo = math.log(lo)
        self._log_step = math.log1p(resolution)
        regular = math.ceil((math.log(hi) - self._log_lo) / self._log_step)
        # [0]: below lo; [1..regular]: regular bins; [regular + 1]: above hi.
        self._counts = [0] * (regular + 2)
        self.count = 0
        self.total = 0.0
        self.min = math.inf
        self.max = -math.inf

    def _upper(self, index: int) -> float:
        if index == 0:
            return self.lo
        if index == len(self._counts) - 1:
            return self.max
        return math.exp(self._log_lo + index * self._log_step)

    def add(self, value: float) -> None:
        """Count one value (NaN is ignored: it has no rank)."""
        if math.isnan(value):
            return
        if value < self.lo:
            index = 0
        elif value >= self.hi:
            index = len(self._counts) - 1
        else:
            index = 1 + int((math.log(value) - self._log_lo) / self._log_step)
            index = min(index, len(self._counts) - 2)  # rounding at the top edge
        self._counts[index] += 1
        self.count += 1
        self.total += value
        self.min = min(self.min, value)
        self.max = max(self.max, value)

    @property
    def mean(self) -> float:
        """Exact mean of the values added (NaN when empty)."""
        return self.total / self.count if self.count else math.nan

    def quantile(self, q: float) -> float:
        """Nearest-rank ``q``-quantile, ``0 <= q <= 1`` (NaN when empty); 0 gives the exact min.

        Raises:
            ValueError: ``q`` outside [0, 1].
        """
        if not 0.0 <= q <= 1.0:
            msg = f"quantile must be within [0, 1], got {q}"
            raise ValueError(msg)
        if not self.count:
            return math.nan
        if q == 0.0:
            return self.min
        rank = max(1, math.ceil(q * self.count))
        seen = 0
        for index, n in enumerate(self._counts):
            seen += n
            if seen >= rank:
                return min(self.max, max(self.min, self._upper(index)))
        return self.max  # pragma: no cover - the counts sum to count


class TraceSampler:
    """Samples truth and app state every ``period`` seconds of the shared clock.

    Args:
        sim: the simulation (ground truth source).
        bus: the app's bus.
        clock: the shared virtual clock.
        period: sampling period, s.
        min_activation: ``[arbiter] min_activation``, from which a behaviour counts as active.
    """

    name = "trace"

    def __init__(
        self,
        sim: Simulation,
        bus: Bus,
        clock: Clock,
        period: float = 0.1,
        *,
        min_activation: float | None = None,
    ) -> None:
        self.sim, self.bus, self.clock, self.period = sim, bus, clock, period
        stats = BehaviourStats() if min_activation is None else BehaviourStats(min_activation)
        self.trace = Trace(behaviours=stats)
        # Every cycle, synchronously with its publish: a queue polled at the sampling rate
        # could overflow in a burst of cycles and drop some.
        self._arbiter = bus.watch([Topics.ARBITER_DEBUG.name], self._on_arbiter)
        self._status = bus.latest(MISSION_STATUS, "demo.trace")
        self._contour = bus.queue(Topics.CONTOUR, "demo.trace", maxsize=256)
        self._sonar = bus.latest(Topics.SONAR, "demo.trace")

    def _on_arbiter(self) -> None:
        debug = self.bus.last(Topics.ARBITER_DEBUG)
        if debug is not None:
            self.trace.behaviours.add(debug)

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
        debug = self.bus.last(Topics.ARBITER_DEBUG)
        if debug is not None:
            # the dict is the cycle's own (built anew every cycle): kept, not copied
            self.trace.activations.append((self.clock.now(), debug.activations))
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
        try:
            while True:
                self._classifications()
                self._sample()
                next_t += self.period
                await self.clock.sleep_until(next_t)
        finally:
            self._arbiter.close()
