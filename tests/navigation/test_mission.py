"""Mission state machine: acquisition, corners, circuits, depth legs, finish, timeouts."""

from __future__ import annotations

from collections.abc import Callable

import pytest
from pydantic import ValidationError

from rovapp.behaviours.references import WallSide
from rovapp.bus import Bus
from rovapp.clock import VirtualClock
from rovapp.messages import ContourClass, DepthReading, HeadingReading, RangeReading, Topics
from rovapp.mission import (
    MISSION_STATUS,
    VEHICLE_REQUEST,
    Mission,
    MissionConfig,
    MissionTimeouts,
    Phase,
)

from .scans import corner_ranges, scan, wall_ranges

DT = 0.05


class Rig:
    """A mission on a virtual clock with an ideal vehicle: it is wherever the test says."""

    def __init__(
        self,
        config: MissionConfig,
        *,
        dt: float = DT,
        start: float = 0.0,
        shared: tuple[VirtualClock, Bus, Mission] | None = None,
    ) -> None:
        self.dt = dt  # a power of two makes every step time exact (boundary tests)
        if shared is None:
            self.clock = VirtualClock(start)
            self.bus = Bus(self.clock)
            self.mission = Mission(config, self.bus)
        else:  # an app's mission on its clock and bus (a lifecycle test drives it to its end)
            self.clock, self.bus, self.mission = shared
        self.heading: float | None = 90.0
        self.range: float | None = 0.65
        self.depth: float | None = 0.4
        self.contour: tuple[int, float] | None = None
        self.ranges: tuple[float, ...] | None = None
        self.follow_target = True  # the heading jumps to any explicit heading target
        self.statuses = self.bus.queue(MISSION_STATUS, "test", maxsize=100_000)
        self.requests = self.bus.queue(VEHICLE_REQUEST, "test")

    async def run(self, seconds: float, until: Callable[[Mission], bool] | None = None) -> None:
        end = self.clock.now() + seconds
        while self.clock.now() < end - 1e-9:
            now = self.clock.now()
            if self.heading is not None:  # None: the compass is silent
                self.bus.publish(Topics.HEADING, HeadingReading(now, self.heading % 360.0, "t"))
            if self.depth is not None:
                self.bus.publish(Topics.DEPTH, DepthReading(now, self.depth, 0.0, 20.0, "t"))
            if self.range is not None:
                self.bus.publish(Topics.PING1D, RangeReading(now, self.range, 1.0))
            if self.contour is not None:
                label, p = self.contour
                conf = p if label else 1 - p
                self.bus.publish(Topics.CONTOUR, ContourClass(now, label, conf, p))
            if self.ranges is not None:
                self.bus.publish(Topics.SONAR, scan(now, self.ranges))
            self.mission.step(now)
            target = self.mission.heading_target_deg
            if self.follow_target and target is not None:
                self.heading = target
            if until is not None and until(self.mission):
                return
            await self.clock.advance(self.dt)

    async def corner(self) -> None:
        """Follow until the corner is taken and the next wall re-acquired."""
        self.contour = (0, 0.1)
        await self.run(10.0, lambda m: m.phase is Phase.FOLLOW)
        await self.run(6.0)  # past min_wall_time_s; the wall label arms the detector
        self.contour = (1, 0.9)
        await self.run(1.0, lambda m: m.phase is Phase.TURN)
        assert self.mission.phase is Phase.TURN
        self.contour = (0, 0.1)
        await self.run(20.0, lambda m: m.phase not in (Phase.TURN, Phase.REACQUIRE))


def fast(**kw) -> MissionConfig:
    return MissionConfig(acquire=False, settle_s=0.5, **kw)


async def test_scan_finds_the_nearest_wall_then_approaches_it() -> None:
    rig = Rig(MissionConfig(settle_s=0.5))
    rig.follow_target = False
    rig.heading = 0.0
    rig.range = 1.32

    # The vehicle turns as the scan asks; the Ping1D is shortest at heading 42°.
    def turn_and_range(m: Mission) -> bool:
        target = m.heading_target_deg
        if target is not None:
            rig.heading = (rig.heading + (10.0 if m.phase is Phase.SCAN else 0.0)) % 360.0
            if m.phase is Phase.ALIGN:
                rig.heading = target
        offset = abs((rig.heading - 42.0 + 180.0) % 360.0 - 180.0)
        rig.range = 0.9 + offset / 100.0
        return m.phase is Phase.APPROACH

    assert rig.mission.phase is Phase.SCAN
    await rig.run(120.0, turn_and_range)
    assert rig.mission.phase is Phase.APPROACH
    assert rig.heading == pytest.approx(40.0, abs=10.0)
    assert rig.mission.heading_target_deg is None  # now parallel to the wall by sonar
    assert rig.mission.surge_command == 0.0
    rig.range = 0.66
    await rig.run(5.0, lambda m: m.phase is Phase.FOLLOW)
    status = rig.mission.status(rig.clock.now())
    assert status.phase is Phase.FOLLOW and status.wall == 4  # heading ~north: west wall
    assert rig.mission.surge_command == rig.mission.config.cruise_surge


async def test_a_corner_brakes_turns_and_reacquires_the_next_wall() -> None:
    rig = Rig(fast())
    await rig.run(3.0, lambda m: m.phase is Phase.FOLLOW)
    assert rig.mission.status(rig.clock.now()).wall == 1
    await rig.run(6.0)
    rig.contour = (1, 0.9)  # a corner seen before any wall label: not armed yet
    await rig.run(1.0)
    assert rig.mission.phase is Phase.FOLLOW
    rig.contour = (0, 0.2)
    await rig.run(0.5)
    rig.contour = (1, 0.9)
    await rig.run(0.2)
    assert rig.mission.phase is Phase.TURN
    # Braking first: reverse surge, heading held on the old wall, no wall to hold.
    assert rig.mission.surge_command < 0
    assert rig.mission.heading_target_deg == pytest.approx(90.0)
    assert rig.mission.wall_distance_m is None
    await rig.run(1.5, lambda m: m.phase is Phase.REACQUIRE)
    assert rig.heading == pytest.approx(180.0)  # turned to wall 2's heading
    assert rig.mission.phase is Phase.REACQUIRE
    await rig.run(2.0, lambda m: m.phase is Phase.FOLLOW)
    status = rig.mission.status(rig.clock.now())
    assert status.wall == 2 and status.walls_in_circuit == 1 and status.corners_detected == 1


async def follow_armed(rig: Rig) -> None:
    """Into FOLLOW, past min_wall_time_s, with a wall label that arms the corner detector."""
    rig.contour = (0, 0.1)
    await rig.run(3.0, lambda m: m.phase is Phase.FOLLOW)
    assert rig.mission.phase is Phase.FOLLOW
    await rig.run(6.0)


def test_the_corner_threshold_is_the_papers_decision_rule() -> None:
    # The class with the larger averaged output: a corner at 0.5, not above it.
    assert MissionConfig().corner_confidence == 0.5


@pytest.mark.parametrize(
    ("threshold", "confidence", "turns"),
    [
        (None, 0.5, True),  # the default 0.5: exactly at it is a corner
        (None, 0.4999, False),  # just below it is not
        (None, 0.51, True),
        (0.7, 0.7, True),  # a configured threshold: the same boundary
        (0.7, 0.6999, False),
    ],
)
async def test_a_corner_at_exactly_the_threshold_turns_just_below_does_not(
    threshold: float | None, confidence: float, turns: bool
) -> None:
    rig = Rig(fast() if threshold is None else fast(corner_confidence=threshold))
    await follow_armed(rig)
    rig.contour = (1, confidence)  # label 1 (corner) with that averaged confidence
    await rig.run(2.0, lambda m: m.phase is not Phase.FOLLOW)
    status = rig.mission.status(rig.clock.now())
    assert rig.mission.phase is (Phase.TURN if turns else Phase.FOLLOW)
    assert status.corners_detected == (1 if turns else 0)
    assert status.corners_forced == 0


async def test_backs_off_when_the_next_wall_is_too_close_to_turn() -> None:
    rig = Rig(fast())
    await rig.run(3.0, lambda m: m.phase is Phase.FOLLOW)
    rig.contour = (0, 0.1)
    await rig.run(6.0)
    rig.ranges = corner_ranges(0.8, 0.2)  # the next wall 0.2 m ahead of the sonar
    rig.contour = (1, 0.9)
    await rig.run(2.0)
    assert rig.mission.phase is Phase.TURN
    assert rig.mission.surge_command < 0  # reversing, heading still on the old wall
    assert rig.mission.heading_target_deg == pytest.approx(90.0)
    rig.ranges = corner_ranges(0.8, 0.6)
    await rig.run(0.3)
    assert rig.heading == pytest.approx(180.0)  # clear: it turned
    assert rig.mission.surge_command == 0.0


async def test_front_safety_net_turns_when_the_classifier_misses() -> None:
    rig = Rig(fast())
    await rig.run(3.0, lambda m: m.phase is Phase.FOLLOW)
    rig.contour = (0, 0.1)  # the classifier keeps saying "wall"
    rig.ranges = wall_ranges(0.8)
    await rig.run(6.0)
    assert rig.mission.phase is Phase.FOLLOW
    rig.ranges = corner_ranges(0.8, 0.25)
    await rig.run(2.0, lambda m: m.phase is Phase.TURN)
    status = rig.mission.status(rig.clock.now())
    assert status.phase is Phase.TURN
    assert status.corners_forced == 1 and status.corners_detected == 0


async def test_full_plan_circuits_depths_surface_and_disarm() -> None:
    cfg = fast(circuits_per_depth=1, depths_m=(0.0, 2.0))
    rig = Rig(cfg)
    assert rig.mission.depth_ref_m == cfg.min_leg_depth_m  # 0.0 m runs submerged
    for _ in range(4):
        await rig.corner()
    status = rig.mission.status(rig.clock.now())
    assert status.circuits_completed == 1
    assert rig.mission.phase is Phase.DEPTH_CHANGE
    assert rig.mission.depth_ref_m == 2.0 and rig.mission.surge_command == 0.0
    assert rig.mission.wall_distance_m == 0.65  # holds the wall while descending
    await rig.run(2.0)
    assert rig.mission.phase is Phase.DEPTH_CHANGE
    rig.depth = 2.02
    for _ in range(4):
        await rig.corner()
    assert rig.mission.phase is Phase.SURFACE
    assert rig.mission.depth_ref_m == 0.0
    assert rig.requests.poll() is None
    rig.depth = 0.05
    await rig.run(0.2)
    status = rig.mission.status(rig.clock.now())
    assert status.finished and not status.aborted and status.circuits_completed == 2
    requests = [rig.requests.poll(), rig.requests.poll(), rig.requests.poll()]
    assert [r.action for r in requests if r] == ["neutral", "disarm"]
    assert rig.statuses.pending > 0


async def test_a_timeout_aborts_surfaces_and_disarms() -> None:
    rig = Rig(fast(timeouts=MissionTimeouts(approach_s=3.0)))
    rig.range = None  # the wall never shows up
    await rig.run(4.0)
    status = rig.mission.status(rig.clock.now())
    assert status.aborted and status.reason == "approach timeout"
    assert status.phase is Phase.SURFACE and not status.finished
    rig.depth = 0.0
    await rig.run(0.2)
    assert rig.mission.finished
    assert [rig.requests.poll().action, rig.requests.poll().action] == ["neutral", "disarm"]


@pytest.mark.parametrize(
    ("direction", "headings"),
    [
        ("1-2-3-4", {90.0: 1, 180.0: 2, 270.0: 3, 0.0: 4, 85.0: 1}),
        ("4-3-2-1", {270.0: 1, 180.0: 4, 90.0: 3, 0.0: 2, 275.0: 1}),
        # Half a degree either side of the halfway headings between two walls.
        ("1-2-3-4", {134.5: 1, 135.5: 2, 224.5: 2, 225.5: 3}),
        ("4-3-2-1", {224.5: 4, 225.5: 1, 314.5: 1, 315.5: 2}),
    ],
)
def test_wall_numbers_follow_the_direction(direction: str, headings: dict) -> None:
    mission = Mission(MissionConfig(direction=direction), Bus(VirtualClock()))
    for heading, wall in headings.items():
        assert mission._wall_for_heading(heading) == wall, heading
    expected_side = WallSide.PORT if direction == "1-2-3-4" else WallSide.STARBOARD
    assert mission.wall_side is expected_side
    nxt = [mission._next_wall(w) for w in (1, 2, 3, 4)]
    assert nxt == ([2, 3, 4, 1] if direction == "1-2-3-4" else [4, 1, 2, 3])


def test_wall_numbers_turn_with_tank_north() -> None:
    mission = Mission(MissionConfig(tank_north_deg=30.0), Bus(VirtualClock()))
    walls = {120.0: 1, 210.0: 2, 300.0: 3, 30.0: 4, 164.5: 1, 165.5: 2}
    assert {h: mission._wall_for_heading(h) for h in walls} == walls


def test_mission_config_validation() -> None:
    with pytest.raises(ValidationError, match="walls 1, 2, 3 and 4"):
        MissionConfig(wall_distance_m={1: 0.65})
    with pytest.raises(ValidationError):
        MissionConfig(depths_m=())
    custom = MissionConfig(wall_distance_m={1: 0.65, 2: 0.65, 3: 0.65, 4: 1.5})
    assert custom.wall_distance_m[4] == 1.5
