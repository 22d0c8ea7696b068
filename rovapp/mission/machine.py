"""The mission state machine (:class:`Mission`): the phases of :mod:`rovapp.mission` in order."""

from __future__ import annotations

import math

from rovapp.behaviours.geometry import front_distance
from rovapp.behaviours.references import WallSide, wrap_deg
from rovapp.bus import Bus
from rovapp.messages import Topics
from rovapp.mission.config import MissionConfig
from rovapp.mission.status import (
    MISSION_STATUS,
    VEHICLE_REQUEST,
    MissionStatus,
    Phase,
    VehicleRequest,
)

__all__ = ["Mission"]


class Mission:
    """The mission state machine; also the behaviours' :class:`MissionReferences`.

    Args:
        config: the plan.
        bus: to read headings, ranges, scans, depths and contour classes, and to publish
            status and vehicle requests.
    """

    def __init__(self, config: MissionConfig, bus: Bus) -> None:
        self.config = config
        self._bus = bus
        t = config.timeouts
        # Looked up every control cycle (_timeout_for).
        self._timeouts: dict[Phase, float] = {
            Phase.SCAN: t.scan_s,
            Phase.ALIGN: t.align_s,
            Phase.APPROACH: t.approach_s,
            Phase.FOLLOW: t.wall_s,
            Phase.TURN: t.turn_s,
            Phase.REACQUIRE: t.reacquire_s,
            Phase.DEPTH_CHANGE: t.depth_change_s,
            Phase.SURFACE: t.surface_s,
        }
        self._side = config.wall_side
        # Turning towards the open side: clockwise (+) when the wall is on port.
        self._turn_sign = 1.0 if self._side is WallSide.PORT else -1.0
        self._held_since: float | None = None  # set while anyone holds the mission
        self._holders: set[str] = set()  # who holds it: "safety" (a failsafe), "operator"
        self._reset()

    def restart(self) -> None:
        """Back to the plan's first phase, every count at zero (an operator START after an end).

        The mission clock starts again at the next :meth:`step`; holds are kept (the lifecycle
        releases its own).
        """
        holders, held_since = set(self._holders), self._held_since
        self._reset()
        self._holders.update(holders)
        self._held_since = held_since

    def _reset(self) -> None:
        config = self.config
        self._phase = Phase.SCAN if config.acquire else Phase.APPROACH
        self._phase_start: float | None = None
        self._mission_start: float | None = None
        self._settled_since: float | None = None
        self._heading_target: float | None = None
        self._depth_index = 0
        self._depth_ref = self._leg_depth(0)
        self._wall = 0
        self._walls_in_circuit = 0
        self._circuits_at_depth = 0
        self._circuits = 0
        self._corners = 0
        self._forced = 0
        self._corner_armed = False
        self._scan_swept = 0.0
        self._scan_last: float | None = None
        self._scan_best: tuple[float, float] | None = None  # (distance, heading)
        self._finished = False
        self._aborted = False
        self._reason = ""
        self._requests_sent = False
        self._now = 0.0
        self._front_stamp: float | None = None
        self._front_hits = 0
        self._heading_offset = 0.0
        self._turning = False
        self._held_since = None
        self._holders = set()

    # -- MissionReferences ------------------------------------------------------------------
    @property
    def depth_ref_m(self) -> float:
        """Target depth of this phase."""
        return self._depth_ref

    @property
    def wall_distance_m(self) -> float | None:
        """d_w of the current wall; ``None`` while scanning or turning."""
        if self._phase in (Phase.SCAN, Phase.ALIGN, Phase.TURN, Phase.FINISHED):
            return None
        wall = self._wall or self._wall_for_heading(self._heading())
        return self.config.wall_distance_m[wall] if wall else None

    @property
    def wall_side(self) -> WallSide:
        """Side of the followed wall."""
        return self._side

    @property
    def heading_target_deg(self) -> float | None:
        """Explicit heading during SCAN, ALIGN and TURN; ``None`` means "parallel to the wall"."""
        if (self._braking() or self._backing_off()) and self._heading_target is not None:
            # Hold the wall's heading while braking; the 90° turn follows.
            return (self._heading_target - 90.0 * self._turn_sign) % 360.0
        return self._heading_target

    @property
    def surge_command(self) -> float:
        """Cruise surge along a wall, a short reverse at the start of a turn, else 0."""
        if self._phase is Phase.FOLLOW:
            return self.config.cruise_surge
        if self._braking():
            # At cruise speed the vehicle would coast ~0.3 m: brake before turning.
            return -self.config.brake_surge
        if self._backing_off():
            return -0.8 * self.config.brake_surge
        return 0.0

    def _braking(self) -> bool:
        elapsed = self._now - (self._phase_start or 0.0)
        return self._phase is Phase.TURN and not self._turning and elapsed < self.config.brake_s

    # -- state --------------------------------------------------------------------------------
    @property
    def phase(self) -> Phase:
        """Current phase."""
        return self._phase

    @property
    def finished(self) -> bool:
        """True once the mission ended (completed or aborted)."""
        return self._finished

    def status(self, now: float) -> MissionStatus:
        """The current progress record."""
        return MissionStatus(
            now,
            self._phase,
            self._wall,
            self._depth_index,
            self._depth_ref,
            self.wall_distance_m,
            self._circuits,
            self.config.circuits_per_depth * len(self.config.depths_m),
            self._walls_in_circuit,
            self._corners,
            self._forced,
            self._finished,
            self._aborted,
            self._reason,
        )

    # -- inputs -------------------------------------------------------------------------------
    def _heading(self) -> float | None:
        msg = self._bus.last(Topics.HEADING)
        if msg is None or self._bus.is_stale(Topics.HEADING, self.config.sensor_max_age_s):
            return None
        return msg.heading_deg

    def _range(self) -> float | None:
        msg = self._bus.last(Topics.PING1D)
        if msg is None or self._bus.is_stale(Topics.PING1D, self.config.sensor_max_age_s):
            return None
        if msg.confidence < 0.5 or not math.isfinite(msg.distance_m) or msg.distance_m <= 0:
            return None
        return msg.distance_m

    def _depth(self) -> float | None:
        msg = self._bus.last(Topics.DEPTH)
        if msg is None or self._bus.is_stale(Topics.DEPTH, self.config.sensor_max_age_s):
            return None
        return msg.depth_m

    def _wall_for_heading(self, heading: float | None) -> int:
        """Wall number (1..4) followed when travelling parallel to it at ``heading``."""
        if heading is None:
            return 0
        # Port side: along wall 1 (north) the vehicle heads east (90°); starboard: west.
        base = 90.0 if self._side is WallSide.PORT else 270.0
        # Clockwise around the tank the walls are numbered up and the heading grows by 90°
        # per wall, on either side (along wall 1 heading 90° on port, 270° on starboard).
        return 1 + round((heading - self.config.tank_north_deg - base) / 90.0) % 4

    def _nominal_heading(self, wall: int) -> float:
        """Heading along ``wall`` (1..4) by the tank's geometry, without the learned offset."""
        base = 0.0 if self._side is WallSide.PORT else 180.0
        return (self.config.tank_north_deg + base + 90.0 * wall) % 360.0

    def _wall_heading(self, wall: int) -> float:
        """Heading along ``wall`` corrected by the offset learned while following walls."""
        return (self._nominal_heading(wall) + self._heading_offset) % 360.0

    def _learn_offset(self, heading: float | None) -> None:
        # Compass bias and an inexact tank_north_deg show up as a steady difference between
        # the heading held along a wall (the heading behaviour aligns it by sonar) and the
        # geometric one; a slow average of it corrects the turn targets.
        if heading is None or not self._wall:
            return
        sample = wrap_deg(heading - self._nominal_heading(self._wall))
        if abs(sample - self._heading_offset) < 15.0:
            self._heading_offset += 0.01 * (sample - self._heading_offset)

    def _next_wall(self, wall: int) -> int:
        return wall % 4 + 1 if self._side is WallSide.PORT else (wall - 2) % 4 + 1

    def _corner_seen(self, now: float) -> bool:
        msg = self._bus.last(Topics.CONTOUR)
        if msg is None or self._bus.is_stale(Topics.CONTOUR, 2.0):
            return False
        if msg.label == 0:
            self._corner_armed = True
            return False
        return self._corner_armed and msg.confidence >= self.config.corner_confidence

    def _front_distance(self) -> float | None:
        """How far ahead of the sonar the next wall is (latest scan), ``None`` if not in view."""
        scan = self._bus.last(Topics.SONAR)
        if scan is None or self._bus.is_stale(Topics.SONAR, 2.0):
            return None
        return front_distance(scan.angles_deg, scan.ranges_m)

    def _front_blocked(self) -> bool:
        """The safety net: a wall closer ahead than ``front_stop_m`` in two scans running."""
        if self.config.front_stop_m <= 0:
            return False
        scan = self._bus.last(Topics.SONAR)
        if scan is None:
            return False
        if scan.stamp == self._front_stamp:
            return self._front_hits >= 2
        self._front_stamp = scan.stamp
        ahead = self._front_distance()
        hit = ahead is not None and ahead < self.config.front_stop_m
        # Two scans in a row: a single spurious short return must not start a turn.
        self._front_hits = self._front_hits + 1 if hit else 0
        return self._front_hits >= 2

    def _backing_off(self) -> bool:
        """After braking: reverse while the next wall is too close to turn in place."""
        if self._phase is not Phase.TURN or self._braking() or self._turning:
            return False
        ahead = self._front_distance()
        elapsed = self._now - (self._phase_start or 0.0)
        if (
            ahead is None
            or ahead >= self.config.turn_clearance_m
            or elapsed > self.config.brake_s + 10
        ):
            self._turning = True  # once rotating, never back to backing off
            return False
        return True

    # -- failsafe hooks (rovapp.safety) -----------------------------------------------------
    @property
    def held(self) -> bool:
        """True while a failsafe or the operator holds the mission (its clocks are stopped)."""
        return self._held_since is not None

    @property
    def holders(self) -> frozenset[str]:
        """Who holds the mission now (empty: it advances)."""
        return frozenset(self._holders)

    @property
    def aborted(self) -> bool:
        """True once the mission was aborted (it then surfaces and finishes)."""
        return self._aborted

    def hold(self, now: float, source: str = "safety") -> None:
        """Stop advancing (a short sensor gap, a PAUSE): phases and timeouts wait for resume.

        Holds by different ``source`` s stack: the mission advances again once every holder
        resumed (a failsafe clearing must not end an operator's pause).
        """
        if self._finished:
            return
        self._holders.add(source)
        if self._held_since is None:
            self._held_since = now

    def resume(self, now: float, source: str = "safety") -> None:
        """Continue where :meth:`hold` stopped; the held time does not count against timeouts."""
        self._holders.discard(source)
        if self._held_since is None or self._holders:
            return
        held = now - self._held_since
        self._held_since = None
        if self._phase_start is not None:
            self._phase_start += held
        if self._mission_start is not None:
            self._mission_start += held
        self._settled_since = None  # settling must be seen again after the gap

    def abort(self, now: float, reason: str) -> None:
        """Abort from outside (a failsafe, an operator ABORT): surface, then finish."""
        self._held_since = None
        self._holders.clear()
        if not self._finished and not self._aborted:
            self._finish(now, reason, aborted=True)

    # -- transitions --------------------------------------------------------------------------
    def _enter(self, phase: Phase, now: float) -> None:
        self._phase = phase
        self._phase_start = now
        self._settled_since = None

    def _settled(self, ok: bool, now: float) -> bool:
        if not ok:
            self._settled_since = None
            return False
        if self._settled_since is None:
            self._settled_since = now
        return now - self._settled_since >= self.config.settle_s

    def _finish(self, now: float, reason: str, *, aborted: bool) -> None:
        self._aborted = self._aborted or aborted
        self._reason = self._reason or reason
        if aborted and self._phase is not Phase.SURFACE:
            self._surface(now)  # an abort still surfaces first
            return
        self._enter(Phase.FINISHED, now)
        self._finished = True
        self._heading_target = None

    def _surface(self, now: float) -> None:
        self._depth_ref = self.config.surface_depth_m
        self._heading_target = None
        self._enter(Phase.SURFACE, now)

    def _timeout_for(self, phase: Phase) -> float:
        return self._timeouts.get(phase, math.inf)

    def step(self, now: float) -> MissionStatus:
        """Advance the state machine one control cycle and publish the status."""
        self._now = now
        if self._mission_start is None:
            self._mission_start = now
            self._phase_start = now
        assert self._phase_start is not None
        if not self._finished and self._held_since is None:
            elapsed = now - self._phase_start
            # Once aborted the mission is surfacing; only the surface timeout still applies.
            if not self._aborted and now - self._mission_start > self.config.timeouts.mission_s:
                self._finish(now, "mission timeout", aborted=True)
            elif elapsed > self._timeout_for(self._phase):
                self._finish(now, f"{self._phase.value} timeout", aborted=True)
            else:
                self._advance(now)
        status = self.status(now)
        self._bus.publish(MISSION_STATUS, status)
        if self._finished and not self._requests_sent:
            self._requests_sent = True
            reason = self._reason or "mission complete"
            self._bus.publish(VEHICLE_REQUEST, VehicleRequest(now, "neutral", reason))
            self._bus.publish(VEHICLE_REQUEST, VehicleRequest(now, "disarm", reason))
        return status

    def _advance(self, now: float) -> None:
        heading = self._heading()
        cfg = self.config
        phase = self._phase
        if phase is Phase.SCAN:
            self._step_scan(now, heading)
        elif phase is Phase.ALIGN:
            err = None if heading is None else wrap_deg(self._heading_target_or(heading) - heading)
            if self._settled(err is not None and abs(err) < cfg.heading_tolerance_deg, now):
                self._heading_target = None
                self._enter(Phase.APPROACH, now)
        elif phase is Phase.APPROACH:
            self._wall = self._wall_for_heading(heading)
            d = self._range()
            target = self.wall_distance_m
            ok = d is not None and target is not None
            if self._settled(ok and abs(d - target) < cfg.distance_tolerance_m, now):  # type: ignore[operator]
                self._start_wall(now)
        elif phase is Phase.FOLLOW:
            self._learn_offset(heading)
            if now - (self._phase_start or now) < cfg.min_wall_time_s:
                self._corner_seen(now)  # keeps arming up to date
                return
            if self._corner_seen(now):
                self._corners += 1
                self._start_turn(now, heading)
            elif self._front_blocked():
                self._forced += 1
                self._start_turn(now, heading)
        elif phase is Phase.TURN:
            if self._braking() or self._backing_off():
                return
            err = None if heading is None else wrap_deg(self._heading_target_or(heading) - heading)
            if err is not None and abs(err) < cfg.heading_tolerance_deg:
                self._heading_target = None
                self._wall = self._next_wall(self._wall)
                self._enter(Phase.REACQUIRE, now)
        elif phase is Phase.REACQUIRE:
            d = self._range()
            target = self.wall_distance_m
            ok = d is not None and target is not None
            if self._settled(ok and abs(d - target) < 2 * cfg.distance_tolerance_m, now):  # type: ignore[operator]
                self._wall_done(now)
        elif phase is Phase.DEPTH_CHANGE:
            depth = self._depth()
            ok = depth is not None and abs(depth - self._depth_ref) < cfg.depth_tolerance_m
            if self._settled(ok, now):
                self._start_wall(now)
        elif phase is Phase.SURFACE:
            depth = self._depth()
            if depth is not None and depth < cfg.surfaced_below_m:
                self._finish(now, "", aborted=False)

    def _leg_depth(self, index: int) -> float:
        return max(self.config.depths_m[index], self.config.min_leg_depth_m)

    def _heading_target_or(self, heading: float) -> float:
        return heading if self._heading_target is None else self._heading_target

    def _step_scan(self, now: float, heading: float | None) -> None:
        if heading is None:
            return
        if self._scan_last is None:
            self._scan_last = heading
        self._scan_swept += abs(wrap_deg(heading - self._scan_last))
        self._scan_last = heading
        d = self._range()
        if d is not None and (self._scan_best is None or d < self._scan_best[0]):
            self._scan_best = (d, heading)
        if self._scan_swept >= 360.0 and self._scan_best is not None:
            self._heading_target = self._scan_best[1]
            self._enter(Phase.ALIGN, now)
            return
        # Lead the heading by a fixed angle: a steady turn without tracking a moving ramp.
        lead = self._turn_sign * min(30.0, self.config.scan_yaw_rate_deg_s)
        self._heading_target = (heading + lead) % 360.0

    def _start_wall(self, now: float) -> None:
        heading = self._heading()
        if self._phase is Phase.APPROACH and heading is not None and self._wall:
            self._heading_offset = wrap_deg(heading - self._nominal_heading(self._wall))
        self._walls_in_circuit = 0
        self._corner_armed = False
        self._enter(Phase.FOLLOW, now)

    def _start_turn(self, now: float, heading: float | None) -> None:
        self._front_hits = 0
        self._turning = False
        # Turn to the next wall's heading (geometry + learned offset), not "current + 90°":
        # near a corner the heading may already have been pulled off the wall.
        self._heading_target = self._wall_heading(self._next_wall(self._wall))
        self._enter(Phase.TURN, now)

    def _wall_done(self, now: float) -> None:
        self._walls_in_circuit += 1
        self._corner_armed = False
        if self._walls_in_circuit < 4:
            self._enter(Phase.FOLLOW, now)
            return
        self._walls_in_circuit = 0
        self._circuits += 1
        self._circuits_at_depth += 1
        if self._circuits_at_depth < self.config.circuits_per_depth:
            self._enter(Phase.FOLLOW, now)
        elif self._depth_index + 1 < len(self.config.depths_m):
            self._depth_index += 1
            self._circuits_at_depth = 0
            self._depth_ref = self._leg_depth(self._depth_index)
            self._enter(Phase.DEPTH_CHANGE, now)
        else:
            self._surface(now)
