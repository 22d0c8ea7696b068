"""Mission headings found by mutation testing (room ``mission``): the scan, the turn targets.

What the heading behaviour is told to hold: the scan's lead on either side, where the scan
stops and which heading it keeps, the learned compass offset that corrects the turn targets,
braking and backing off before a turn, and when a turn ends. Times are multiples of 1/8 s so
every threshold is met exactly, never by rounding.
"""

from __future__ import annotations

import pytest

from rovapp.behaviours.geometry import front_distance
from rovapp.messages import RangeReading, Topics
from rovapp.mission import MissionConfig, Phase

from .scans import SECTOR, corner_ranges, wall_ranges
from .test_mission import Rig, fast

DT = 0.125  # exact in binary: elapsed times hit a threshold exactly


@pytest.mark.parametrize(
    ("direction", "rate", "heading", "target"),
    [
        ("1-2-3-4", 20.0, 350.0, 10.0),  # wall on port: clockwise, across north
        ("4-3-2-1", 20.0, 10.0, 350.0),  # wall on starboard: anticlockwise
        ("1-2-3-4", 45.0, 100.0, 130.0),  # the lead is at most 30°
        ("4-3-2-1", 45.0, 100.0, 70.0),
    ],
)
async def test_the_scan_leads_the_heading_towards_the_open_side(
    direction: str, rate: float, heading: float, target: float
) -> None:
    rig = Rig(MissionConfig(direction=direction, scan_yaw_rate_deg_s=rate))
    rig.follow_target = False
    rig.heading = heading
    rig.ranges = corner_ranges(0.8, 0.2)  # a wall close ahead: no reason to back off here
    await rig.run(DT)
    assert rig.mission.phase is Phase.SCAN
    assert rig.mission.heading_target_deg == pytest.approx(target)
    assert rig.mission.surge_command == 0.0


def _ping(rig: Rig, distance: float, confidence: float = 1.0) -> None:
    rig.bus.publish(Topics.PING1D, RangeReading(rig.clock.now(), distance, confidence))


async def test_the_scan_stops_after_exactly_one_turn_and_keeps_the_first_nearest_heading() -> None:
    rig = Rig(MissionConfig(settle_s=0.5), dt=DT)
    rig.follow_target = False
    rig.range = None  # the Ping1D readings are published here, each with its confidence
    readings = {
        40.0: (0.9, 0.5),  # the nearest wall, at exactly the lowest usable confidence
        100.0: (0.5, 0.49),  # nearer, but too unsure to use
        220.0: (0.9, 1.0),  # as near as at 40°: the first one seen is kept
        300.0: (0.0, 1.0),  # no distance: not a reading
    }
    headings = [10.0 * k for k in range(36)] + [359.0, 0.0]  # 350° swept, then 359°, 360°
    for heading in headings:
        rig.heading = heading
        _ping(rig, *readings.get(heading, (1.5, 1.0)))
        await rig.run(DT)
        if heading != 0.0 or rig.clock.now() < 1.0:
            assert rig.mission.phase is Phase.SCAN, heading  # 359° is not yet a turn
    assert rig.mission.phase is Phase.ALIGN  # 360° is
    assert rig.mission.heading_target_deg == 40.0


async def test_a_scan_without_a_usable_reading_keeps_turning() -> None:
    rig = Rig(MissionConfig())
    rig.follow_target = False
    rig.range = None
    rig.heading = 0.0
    for k in range(80):  # more than two turns
        rig.heading = (rig.heading + 10.0) % 360.0
        _ping(rig, (float("inf"), float("nan"))[k % 2])
        await rig.run(DT)
    assert rig.mission.phase is Phase.SCAN


async def test_align_needs_a_heading_strictly_within_the_tolerance() -> None:
    rig = Rig(MissionConfig(settle_s=0.5), dt=DT)
    rig.follow_target = False
    rig.heading = 0.0
    for _ in range(37):  # one full turn, the Ping1D nearest at 0°
        rig.heading = (rig.heading + 10.0) % 360.0
        rig.range = 0.8 if rig.heading == 0.0 else 1.2
        await rig.run(DT)
    assert rig.mission.phase is Phase.ALIGN and rig.mission.heading_target_deg == 0.0
    rig.heading = 5.0  # exactly the tolerance off
    await rig.run(2.0)
    assert rig.mission.phase is Phase.ALIGN
    rig.heading = None  # the compass falls silent: nothing to settle on
    await rig.run(3.0)
    assert rig.mission.phase is Phase.ALIGN
    rig.heading = 355.125  # just within, on the other side
    await rig.run(0.5)
    assert rig.mission.phase is Phase.ALIGN  # settling
    await rig.run(DT)
    assert rig.mission.phase is Phase.APPROACH
    assert rig.mission.heading_target_deg is None


async def _follow(rig: Rig, seconds: float = 6.0) -> None:
    """Into FOLLOW (the classifier saying "wall") and ``seconds`` along the wall."""
    rig.contour = (0, 0.1)
    await rig.run(5.0, lambda m: m.phase is Phase.FOLLOW)
    assert rig.mission.phase is Phase.FOLLOW
    await rig.run(seconds)


async def _corner_to_reacquire(rig: Rig) -> None:
    rig.contour = (1, 0.9)
    await rig.run(1.0, lambda m: m.phase is Phase.TURN)
    assert rig.mission.phase is Phase.TURN
    rig.contour = (0, 0.1)
    await rig.run(20.0, lambda m: m.phase is Phase.REACQUIRE)
    assert rig.mission.phase is Phase.REACQUIRE


@pytest.mark.parametrize(
    ("kw", "approach_heading", "turn_to"),
    [
        ({}, 90.0, 180.0),  # the tank's geometry
        ({}, 95.0, 185.0),  # the compass reads 5° more along wall 1: so it does along wall 2
        ({"tank_north_deg": 200.0}, 290.0, 20.0),
        ({"tank_north_deg": 175.0}, 275.0, 5.0),  # 355° + 10° learned: across north
        ({"direction": "4-3-2-1"}, 275.0, 185.0),  # starboard: wall 1 → wall 4
    ],
)
async def test_the_turn_goes_to_the_next_walls_heading_plus_the_offset_learned_on_approach(
    kw: dict, approach_heading: float, turn_to: float
) -> None:
    rig = Rig(fast(**kw))
    rig.heading = approach_heading
    await _follow(rig)
    await _corner_to_reacquire(rig)
    assert rig.heading == pytest.approx(turn_to, abs=1e-9)


def _learned(offset: float, sample: float, steps: int) -> float:
    """The offset after ``steps`` cycles along a wall at ``sample`` degrees off the geometry."""
    for _ in range(steps):
        if abs(sample - offset) < 15.0:
            offset += 0.01 * (sample - offset)
    return offset


@pytest.mark.parametrize(
    ("direction", "approach_heading", "follow_heading"),
    [
        ("1-2-3-4", 90.0, 95.0),  # a slow average towards the 5° seen along the wall
        ("1-2-3-4", 90.0, 85.0),  # the other sign
        ("1-2-3-4", 90.0, 104.875),  # just within 15° of what was learned: still a bias
        ("1-2-3-4", 90.0, 105.0),  # 15° off: the vehicle is turning, not a bias; nothing learned
        ("1-2-3-4", 100.0, 104.0),  # from a 10° offset learned on approach
        ("4-3-2-1", 270.0, 275.0),  # starboard: along wall 1 at 270°, then to wall 4 at 180°
        ("4-3-2-1", 270.0, 265.0),
    ],
)
async def test_the_offset_is_learned_slowly_along_a_wall_and_not_from_a_turn_away(
    direction: str, approach_heading: float, follow_heading: float
) -> None:
    nominal = 90.0 if direction == "1-2-3-4" else 270.0  # wall 1's heading by the geometry
    rig = Rig(fast(direction=direction))
    rig.heading = approach_heading
    rig.contour = (0, 0.1)
    await rig.run(5.0, lambda m: m.phase is Phase.FOLLOW)
    rig.heading = follow_heading
    await rig.run(6.0)
    rig.contour = (1, 0.9)
    await rig.run(1.0, lambda m: m.phase is Phase.TURN)
    follow_steps = 0
    while rig.statuses.pending:
        status = rig.statuses.poll()
        follow_steps += status is not None and status.phase is Phase.FOLLOW
    rig.contour = (0, 0.1)
    await rig.run(20.0, lambda m: m.phase is Phase.REACQUIRE)
    # Each FOLLOW cycle but the one that entered it learns; the cycle that turned learns too.
    offset = _learned(approach_heading - nominal, follow_heading - nominal, follow_steps)
    assert rig.heading == pytest.approx(180.0 + offset, abs=1e-6)  # wall 2 (port), 4 (stbd)
    assert (offset != approach_heading - nominal) is (follow_heading != 105.0)


async def test_a_depth_change_keeps_the_learned_offset() -> None:
    rig = Rig(fast(circuits_per_depth=1, depths_m=(0.5, 1.0)))
    rig.depth = 0.5
    for _ in range(4):
        await rig.corner()
    assert rig.mission.phase is Phase.DEPTH_CHANGE
    assert rig.heading == pytest.approx(90.0)  # back on wall 1
    rig.heading = 98.0  # pushed off while descending
    rig.depth = 1.0
    await rig.run(3.0, lambda m: m.phase is Phase.FOLLOW)
    assert rig.mission.phase is Phase.FOLLOW
    rig.heading = 90.0  # the wall behaviour has it parallel again
    await _follow(rig)
    await _corner_to_reacquire(rig)
    assert rig.heading == pytest.approx(180.0, abs=1e-9)  # nothing learned from the push


async def _forced_turn(rig: Rig, ranges: tuple[float, ...]) -> float:
    """Follow with ``ranges`` in every scan until the front net turns; the time it did."""
    rig.ranges = ranges
    await _follow(rig, 0.0)
    await rig.run(10.0, lambda m: m.phase is Phase.TURN)
    assert rig.mission.phase is Phase.TURN
    return rig.clock.now()


async def test_braking_then_backing_off_for_at_most_ten_seconds() -> None:
    cfg = fast(brake_s=1.0, brake_surge=0.5)
    rig = Rig(cfg, dt=DT)
    start = await _forced_turn(rig, corner_ranges(0.8, 0.2))  # the next wall too close to turn
    assert rig.mission.heading_target_deg == 90.0  # the old wall's heading, first
    assert rig.mission.surge_command == -0.5
    await rig.run(1.0 - (rig.clock.now() - start))  # up to 7/8 s after the turn began
    assert rig.clock.now() == start + 1.0
    assert rig.mission.surge_command == -0.5  # still braking
    await rig.run(DT)  # exactly brake_s: backing off
    assert rig.mission.surge_command == pytest.approx(-0.4)
    await rig.run(10.0)  # up to exactly brake_s + 10 s
    assert rig.mission.surge_command == pytest.approx(-0.4)
    assert rig.mission.heading_target_deg == 90.0
    await rig.run(DT)  # past it: turn in place however close the wall is
    assert rig.mission.surge_command == 0.0
    assert rig.mission.heading_target_deg == 180.0


async def test_a_late_turn_still_backs_off() -> None:
    rig = Rig(fast(), dt=DT)
    await _follow(rig, 12.0)  # the turn starts after more than brake_s + 10 s of mission
    rig.ranges = corner_ranges(0.8, 0.2)
    await rig.run(2.0, lambda m: m.phase is Phase.TURN)
    await rig.run(3.0)
    assert rig.mission.phase is Phase.TURN and rig.mission.surge_command < 0


async def test_once_turning_it_never_backs_off_again() -> None:
    rig = Rig(fast(), dt=DT)
    rig.follow_target = False
    await _forced_turn(rig, corner_ranges(0.8, 0.2))
    await rig.run(2.0)
    assert rig.mission.surge_command < 0  # backing off
    rig.ranges = corner_ranges(0.8, 0.6)  # clear
    await rig.run(DT)
    assert rig.mission.surge_command == 0.0 and rig.mission.heading_target_deg == 180.0
    rig.heading = 120.0  # rotating
    rig.ranges = corner_ranges(0.8, 0.2)  # the wall looks close again
    await rig.run(1.0)
    assert rig.mission.phase is Phase.TURN
    assert rig.mission.surge_command == 0.0 and rig.mission.heading_target_deg == 180.0


async def test_a_wall_exactly_turn_clearance_m_ahead_is_far_enough_to_turn() -> None:
    ranges = corner_ranges(0.8, 0.3)
    ahead = front_distance(SECTOR, ranges)
    assert ahead is not None
    rig = Rig(fast(turn_clearance_m=ahead, front_stop_m=0.4), dt=DT)
    start = await _forced_turn(rig, ranges)
    await rig.run(1.0 - (rig.clock.now() - start) + DT)  # braking over
    assert rig.mission.surge_command == 0.0
    assert rig.mission.heading_target_deg == 180.0


async def test_a_scan_older_than_two_seconds_does_not_keep_it_backing_off() -> None:
    rig = Rig(fast(), dt=DT)
    await _follow(rig)
    rig.ranges = corner_ranges(0.8, 0.2)
    rig.contour = (1, 0.9)  # the classifier turns; one scan shows the wall too close
    await rig.run(DT)
    assert rig.mission.phase is Phase.TURN
    rig.ranges = None  # no newer scan
    rig.contour = (0, 0.1)
    await rig.run(1.875)  # that scan is now 2 s old: still backing off
    assert rig.mission.surge_command < 0
    await rig.run(0.5)
    assert rig.mission.phase is not Phase.TURN
    assert rig.heading == 180.0


async def test_a_vehicle_already_on_the_new_heading_still_brakes_first() -> None:
    rig = Rig(fast(brake_s=0.5), dt=DT)
    rig.follow_target = False
    await _follow(rig)
    rig.contour = (1, 0.9)
    await rig.run(1.0, lambda m: m.phase is Phase.TURN)
    start = rig.clock.now()
    rig.heading = 180.0  # pushed round by the corner
    await rig.run(0.5)  # the entry instant again, then 1/8 .. 3/8 s: braking
    assert rig.clock.now() == start + 0.5
    assert rig.mission.phase is Phase.TURN
    await rig.run(DT)  # braking over, no sonar, already there: the turn is done
    assert rig.mission.phase is Phase.REACQUIRE


async def test_without_braking_a_turn_already_done_ends_at_once() -> None:
    rig = Rig(fast(brake_s=0.0), dt=DT)
    rig.follow_target = False
    await _follow(rig)
    rig.contour = (1, 0.9)
    await rig.run(1.0, lambda m: m.phase is Phase.TURN)
    rig.heading = 180.0
    await rig.run(DT)
    assert rig.mission.phase is Phase.REACQUIRE


async def test_a_turn_ends_strictly_within_the_tolerance_and_waits_for_the_compass() -> None:
    rig = Rig(fast())
    rig.follow_target = False
    await _follow(rig)
    rig.contour = (1, 0.9)
    await rig.run(1.0, lambda m: m.phase is Phase.TURN)
    rig.heading = 175.0  # exactly heading_tolerance_deg short
    await rig.run(3.0)
    assert rig.mission.phase is Phase.TURN
    rig.heading = None
    await rig.run(3.0)
    assert rig.mission.phase is Phase.TURN
    rig.heading = 184.875
    await rig.run(0.1)
    assert rig.mission.phase is Phase.REACQUIRE


async def test_the_front_net_after_a_forced_turn_starts_counting_again() -> None:
    rig = Rig(fast())
    rig.ranges = wall_ranges(0.8)
    await _follow(rig)
    rig.ranges = corner_ranges(0.8, 0.25)
    await rig.run(1.0, lambda m: m.phase is Phase.TURN)
    rig.ranges = None  # no new scan until well along the next wall
    await rig.run(30.0, lambda m: m.phase is Phase.FOLLOW)
    await rig.run(6.0)
    assert rig.mission.phase is Phase.FOLLOW
    rig.ranges = corner_ranges(0.8, 0.25)  # one short scan: not yet
    await rig.run(0.05)
    rig.ranges = None
    await rig.run(1.0)
    assert rig.mission.phase is Phase.FOLLOW
    rig.ranges = corner_ranges(0.8, 0.25)  # a second one in a row
    await rig.run(0.05)
    assert rig.mission.phase is Phase.TURN
    await rig.run(0.5)
    assert rig.mission.status(rig.clock.now()).corners_forced == 2
