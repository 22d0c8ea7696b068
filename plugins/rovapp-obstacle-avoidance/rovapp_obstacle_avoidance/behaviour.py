"""Obstacle avoidance: climb over what a forward-looking Ping1D sees on the path.

The behaviour is a small state machine, stepped once per control cycle:

* **clear** — the path ahead is free. It emits an empty command (it is alive, but moves
  nothing) and reports ``error = 0``. While the mission cruises forward, a forward range below
  ``trigger_m`` starts the avoidance.
* **climb** — brake for ``brake_s`` (reverse surge), then hold still and rise at
  ``climb_heave``. The obstacle is passed over once the beam sees *beyond* it: the range jumps
  by more than ``clear_jump_m`` above the closest range seen. Climbing then goes on for
  ``climb_margin_m`` more, because the beam's lower edge clears the top before the hull does.
  Something still in the beam after ``max_climb_m`` of climbing (or at ``min_depth_m``) is
  not passable — the next wall at a corner looks exactly like this to a single beam — so the
  behaviour gives up: back to **clear**, ignoring the range until the mission turns or the
  range opens up again, and the mission's own corner handling takes over.
* **pass** — hold the altitude (heave 0: ArduSub's ALT_HOLD keeps it) and move on at the
  mission's surge until the vehicle has travelled the obstacle's range plus ``pass_extra_m``
  (obstacle length allowance + hull + margin). There is no odometer, but the beam now sees
  whatever lies beyond the obstacle, and its range shrinks by exactly the distance travelled.
  ``pass_s`` bounds this (open water ahead, a turn). Then back to **clear**, and the depth
  behaviour takes the vehicle down again. A new obstacle closer than ``trigger_m`` goes back
  to **climb**.

``error`` — the arbiter's input — says whether an avoidance is in progress: 1 while climbing
or passing, else 0. The rule base (``obstacle`` input, terms ``clear``/``near``) turns that into
activations: near → the depth and cruise behaviours off, this behaviour owning heave and surge.

A stale or low-confidence forward range, or a stale depth while climbing, starves the behaviour:
it returns ``None``, never a command from old data. ``error`` then keeps saying whether an
avoidance is in progress rather than becoming "unknown" (``None``, which the arbiter reads as
half near): the forward Ping1D is blind inside 0.5 m, so it goes quiet at every corner, and
half-activating the cruise behaviour there would halve the mission's braking (into the stick
dead band) and drive the vehicle into the next wall. Starved mid-avoidance, the depth and
cruise behaviours stay off and ArduSub's ALT_HOLD holds the vehicle where it is: never
descending blind onto the obstacle. Deactivation resets everything (``error`` ``None``).
"""

from __future__ import annotations

import math
from enum import StrEnum
from typing import ClassVar

from pydantic import Field

from rovapp.bus import LatestValue, Topic
from rovapp.messages import BehaviourCommand, DepthReading, Dof, RangeReading, Topics
from rovapp.models import StrictModel
from rovapp.plugins import Lifecycle, PluginContext

__all__ = ["AvoidState", "ObstacleAvoidance", "ObstacleAvoidanceConfig"]


class AvoidState(StrEnum):
    """Where the avoidance is."""

    CLEAR = "clear"
    CLIMB = "climb"
    PASS = "pass"


class ObstacleAvoidanceConfig(StrictModel):
    """``[behaviours.<name>]`` with ``plugin = "obstacle_avoidance"``."""

    topic: str = Field(
        "sensors.ping1d_forward",
        min_length=1,
        description="bus topic of the forward Ping1D (its driver's `topic`)",
    )
    max_age_s: float = Field(0.5, gt=0, le=10, description="forward range staleness limit")
    min_confidence: float = Field(0.5, ge=0, le=1, description="lower confidence is invalid")
    trigger_m: float = Field(
        0.9, gt=0, le=30, description="forward range that starts the avoidance"
    )
    clear_jump_m: float = Field(
        0.4, gt=0, le=30, description="range jump above the closest range that means 'passed over'"
    )
    climb_heave: float = Field(0.5, gt=0, le=1, description="heave command while climbing (up)")
    climb_margin_m: float = Field(
        0.25, ge=0, le=5, description="climb this much more after the beam cleared the obstacle"
    )
    max_climb_m: float = Field(
        1.2, gt=0, le=100, description="give up (a wall, not an obstacle) after climbing this much"
    )
    min_depth_m: float = Field(0.3, ge=-0.5, le=100, description="never climb above this depth")
    depth_max_age_s: float = Field(0.5, gt=0, le=10, description="depth staleness limit")
    brake_s: float = Field(1.0, ge=0, le=10, description="reverse surge this long at the start")
    brake_surge: float = Field(0.1, ge=0, le=1, description="reverse surge while braking")
    pass_extra_m: float = Field(
        0.9,
        ge=0,
        le=30,
        description="travel this much beyond the obstacle's range before descending "
        "(obstacle length + hull length from the bow sensor + margin)",
    )
    pass_s: float = Field(
        40.0, gt=0, le=600, description="descend after this long passing, whatever the range"
    )
    pass_surge: float = Field(
        0.077, ge=0, le=1, description="surge while passing when there is no mission service"
    )
    only_when_cruising: bool = Field(
        True,
        description="trigger only while the mission's surge is forward (not at a corner turn, "
        "where the next wall ahead is expected)",
    )


class ObstacleAvoidance:
    """The ``obstacle_avoidance`` behaviour (heave and surge).

    Args:
        config: the validated ``[behaviours.<name>]`` table.
        ctx: the plugin context; ``ctx.services["mission"]`` (optional) gives the cruise surge.

    Attributes:
        error: the arbiter's input: 1.0 while avoiding, else 0.0 (also when starved); ``None``
            only before the first step and while inactive.
        avoid_state: where the state machine is.
    """

    Config: ClassVar[type[ObstacleAvoidanceConfig]] = ObstacleAvoidanceConfig
    dofs = frozenset({Dof.SURGE, Dof.HEAVE})

    def __init__(self, config: ObstacleAvoidanceConfig, ctx: PluginContext) -> None:
        # Constructors do no I/O: subscribing only registers with the in-process bus.
        self.name = ctx.name
        self.config = config
        self._bus = ctx.bus
        self._log = ctx.log
        self._mission = ctx.services.get("mission")
        self._range_topic = (
            Topics.PING1D
            if config.topic == Topics.PING1D.name
            else Topic(config.topic, RangeReading)
        )
        self._range: LatestValue[RangeReading] = ctx.bus.latest(
            self._range_topic, f"behaviours.{self.name}"
        )
        self._depth: LatestValue[DepthReading] = ctx.bus.latest(
            Topics.DEPTH, f"behaviours.{self.name}"
        )
        self._state = Lifecycle.CONFIGURED
        self.error: float | None = None
        self.avoid_state = AvoidState.CLEAR
        self._since = 0.0
        self._closest = math.inf
        self._cleared_depth: float | None = None
        self._start_depth: float | None = None
        self._pass_from = math.inf
        self._pass_needed = 0.0
        #: Set after giving up on something that could not be climbed over.
        self.ignoring = False

    # -- lifecycle ------------------------------------------------------------------------
    @property
    def state(self) -> Lifecycle:
        """Current lifecycle state."""
        return self._state

    def activate(self) -> None:
        """Enter the active state (idempotent)."""
        self._state = Lifecycle.ACTIVE

    def deactivate(self) -> None:
        """Enter the inactive state (idempotent); the avoidance starts over when re-activated."""
        if self._state is not Lifecycle.INACTIVE:
            self._state = Lifecycle.INACTIVE
            self._enter(AvoidState.CLEAR, 0.0)
            self.ignoring = False
            self.error = None

    # -- inputs ---------------------------------------------------------------------------
    def _fresh_range(self, now: float) -> RangeReading | None:
        cfg = self.config
        reading = self._range.peek()
        if reading is None or self._bus.is_stale(self._range_topic, cfg.max_age_s):
            return None
        if now - reading.stamp > cfg.max_age_s or reading.confidence < cfg.min_confidence:
            return None
        return reading if math.isfinite(reading.distance_m) else None

    def _fresh_depth(self, now: float) -> float | None:
        reading = self._depth.peek()
        limit = self.config.depth_max_age_s
        if reading is None or self._bus.is_stale(Topics.DEPTH, limit):
            return None
        if now - reading.stamp > limit or not math.isfinite(reading.depth_m):
            return None
        return reading.depth_m

    def _mission_surge(self) -> float:
        surge = getattr(self._mission, "surge_command", None)
        return float(surge) if isinstance(surge, (int, float)) else self.config.pass_surge

    def _cruising(self) -> bool:
        return not self.config.only_when_cruising or self._mission_surge() > 0.0

    # -- state machine --------------------------------------------------------------------
    def _enter(self, state: AvoidState, now: float) -> None:
        if state is not self.avoid_state:
            self._log.info("obstacle.state", behaviour=self.name, state=state.value, t=now)
        self.avoid_state = state
        self._since = now
        self._closest = math.inf
        self._cleared_depth = None
        self._start_depth = None

    def step(self, now: float) -> BehaviourCommand | None:
        """This cycle's command, or ``None`` when inactive or input-starved."""
        if self._state is not Lifecycle.ACTIVE:
            return None
        reading = self._fresh_range(now)
        if reading is None:
            self.error = 0.0 if self.avoid_state is AvoidState.CLEAR else 1.0
            return None
        distance = reading.distance_m
        cfg = self.config
        if self.ignoring and (distance > cfg.trigger_m + cfg.clear_jump_m or not self._cruising()):
            self.ignoring = False  # the mission turned, or the thing ahead went away
        # A new obstacle while passing always counts; from clear, only while cruising.
        may_start = self.avoid_state is AvoidState.PASS or (
            self.avoid_state is AvoidState.CLEAR and self._cruising() and not self.ignoring
        )
        if may_start and distance < cfg.trigger_m:
            self._enter(AvoidState.CLIMB, now)
        if self.avoid_state is AvoidState.CLEAR:
            self.error = 0.0
            return BehaviourCommand(reading.stamp, self.name, {})
        if self.avoid_state is AvoidState.PASS:
            travelled = self._pass_from - distance
            if travelled >= self._pass_needed or now - self._since >= cfg.pass_s:
                self._enter(AvoidState.CLEAR, now)
                self.error = 0.0
                return BehaviourCommand(reading.stamp, self.name, {})
            self.error = 1.0
            surge = max(-1.0, min(1.0, self._mission_surge()))
            return BehaviourCommand(reading.stamp, self.name, {Dof.SURGE: surge, Dof.HEAVE: 0.0})
        return self._climb(now, distance, reading.stamp)

    def _climb(self, now: float, distance: float, stamp: float) -> BehaviourCommand | None:
        cfg = self.config
        depth = self._fresh_depth(now)
        if depth is None:
            self.error = 1.0  # still avoiding: keep depth and cruise off (see module docs)
            return None
        if self._start_depth is None:
            self._start_depth = depth
        self._closest = min(self._closest, distance)
        if distance > self._closest + cfg.clear_jump_m:
            if self._cleared_depth is None:
                self._cleared_depth = depth
        else:
            self._cleared_depth = None  # the obstacle is in the beam again
        limit = max(cfg.min_depth_m, self._start_depth - cfg.max_climb_m)
        cleared = self._cleared_depth
        # Past the margin, or as high as allowed: pass (best effort when the margin is cut).
        if cleared is not None and (depth <= cleared - cfg.climb_margin_m or depth <= limit):
            needed = self._closest + cfg.pass_extra_m
            self._enter(AvoidState.PASS, now)
            self._pass_from, self._pass_needed = distance, needed
            self.error = 1.0
            return BehaviourCommand(stamp, self.name, {Dof.SURGE: 0.0, Dof.HEAVE: 0.0})
        if cleared is None and depth <= limit:
            self._log.info("obstacle.not_passable", behaviour=self.name, range_m=distance)
            self._enter(AvoidState.CLEAR, now)
            self.ignoring = True
            self.error = 0.0
            return BehaviourCommand(stamp, self.name, {})
        self.error = 1.0
        surge = -cfg.brake_surge if now - self._since < cfg.brake_s else 0.0
        heave = -cfg.climb_heave if depth > limit else 0.0  # heave is positive down
        return BehaviourCommand(stamp, self.name, {Dof.SURGE: surge, Dof.HEAVE: heave})
