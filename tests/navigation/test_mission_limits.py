"""Mission limits found by mutation testing (room ``mission``): tolerances, timeouts, inputs.

Each phase's tolerance exactly and just inside it, on both sides; the whole-mission and phase
timeouts exactly at the limit and one cycle past it, also after a hold; stale inputs; the
start values and the end records (status, reason, the vehicle requests). Times are multiples
of 1/8 s and distances of 1/16 m, so every threshold is met exactly, never by rounding.
"""

from __future__ import annotations

import pytest

from rovapp.bus import Bus
from rovapp.clock import VirtualClock
from rovapp.messages import ContourClass, DepthReading, HeadingReading, RangeReading, Topics
from rovapp.mission import Mission, MissionConfig, MissionTimeouts, Phase

from .test_mission import Rig, fast

DT = 0.125
EXACT_WALLS = {1: 0.75, 2: 0.75, 3: 0.75, 4: 0.75}


def exact(**kw) -> MissionConfig:
    """Distances and tolerances exact in binary: d_w 0.75 m, tolerances 0.125 m."""
    return fast(
        wall_distance_m=EXACT_WALLS, distance_tolerance_m=0.125, depth_tolerance_m=0.125, **kw
    )


def test_a_fresh_mission_reports_its_start_values_before_the_first_step() -> None:
    bus = Bus(VirtualClock())
    for cfg, phase in ((MissionConfig(), Phase.SCAN), (fast(), Phase.APPROACH)):
        mission = Mission(cfg, bus)
        # The behaviours may read the references before the mission's first cycle.
        assert mission.surge_command == 0.0 and mission.heading_target_deg is None
        s = mission.status(0.0)
        assert (s.phase, s.wall, s.walls_in_circuit, s.circuits_completed) == (phase, 0, 0, 0)
        assert (s.corners_detected, s.corners_forced, s.wall_distance_m) == (0, 0, None)
        assert s.finished is False and s.aborted is False and s.reason == ""


async def test_a_hold_and_resume_before_the_first_step_change_nothing() -> None:
    rig = Rig(fast(), dt=DT)
    rig.mission.hold(0.0, "operator")
    rig.mission.resume(0.0, "operator")
    await rig.run(1.0)
    assert rig.mission.phase is Phase.FOLLOW


async def test_approach_settles_exactly_settle_s_after_reaching_the_distance() -> None:
    rig = Rig(fast(), dt=DT)  # settle_s 0.5, at the wall distance from the start
    await rig.run(0.5)
    assert rig.mission.phase is Phase.APPROACH
    await rig.run(DT)
    assert rig.mission.phase is Phase.FOLLOW


@pytest.mark.parametrize(("distance", "follows"), [(0.875, False), (0.625, False), (0.8125, True)])
async def test_approach_needs_a_distance_strictly_within_the_tolerance(
    distance: float, follows: bool
) -> None:
    rig = Rig(exact(), dt=DT)
    rig.range = distance
    await rig.run(2.0)
    assert (rig.mission.phase is Phase.FOLLOW) is follows


async def _reacquiring(rig: Rig) -> None:
    rig.contour = (0, 0.1)
    await rig.run(5.0, lambda m: m.phase is Phase.FOLLOW)
    await rig.run(6.0)
    rig.contour = (1, 0.9)
    await rig.run(20.0, lambda m: m.phase is Phase.REACQUIRE)
    assert rig.mission.phase is Phase.REACQUIRE


async def test_reacquire_needs_a_distance_strictly_within_twice_the_tolerance() -> None:
    rig = Rig(exact(), dt=DT)
    await _reacquiring(rig)
    for distance in (1.0, 0.5, 1.0625, None):  # exactly 2 x 0.125 off, both signs; 0.3125 off
        rig.range = distance
        await rig.run(2.0)
        assert rig.mission.phase is Phase.REACQUIRE, distance
    rig.range = 0.9375
    await rig.run(2.0)
    assert rig.mission.phase is Phase.FOLLOW


async def test_a_depth_change_needs_a_depth_strictly_within_the_tolerance() -> None:
    rig = Rig(exact(circuits_per_depth=1, depths_m=(0.5, 2.0)), dt=DT)
    rig.depth = 0.5
    for _ in range(4):
        await rig.corner()
    assert rig.mission.phase is Phase.DEPTH_CHANGE and rig.mission.depth_ref_m == 2.0
    for depth in (2.125, 1.875):
        rig.depth = depth
        await rig.run(2.0)
        assert rig.mission.phase is Phase.DEPTH_CHANGE, depth
    rig.depth = 2.0625
    await rig.run(2.0)
    assert rig.mission.phase is Phase.FOLLOW


async def test_no_corner_before_exactly_min_wall_time_s() -> None:
    rig = Rig(fast(min_wall_time_s=2.0), dt=DT)
    rig.contour = (0, 0.1)
    await rig.run(2.0, lambda m: m.phase is Phase.FOLLOW)
    entered = rig.clock.now()
    await rig.run(1.0)  # the wall label arms the detector
    rig.contour = (1, 0.9)
    await rig.run(1.0)  # up to 1 7/8 s along the wall: too early
    assert rig.mission.phase is Phase.FOLLOW
    await rig.run(DT)
    assert rig.clock.now() - DT == entered + 2.0
    assert rig.mission.phase is Phase.TURN


async def test_the_next_wall_needs_its_own_wall_label_before_a_corner() -> None:
    rig = Rig(fast())
    await _reacquiring(rig)  # the classifier still says "corner" through the turn
    rig.contour = (1, 0.9)
    await rig.run(10.0, lambda m: m.phase is Phase.FOLLOW)
    assert rig.mission.phase is Phase.FOLLOW
    await rig.run(8.0)  # still the old corner's label: not armed on this wall
    assert rig.mission.phase is Phase.FOLLOW
    rig.contour = (0, 0.1)
    await rig.run(0.5)
    rig.contour = (1, 0.9)
    await rig.run(0.2)
    assert rig.mission.phase is Phase.TURN
    assert rig.mission.status(rig.clock.now()).corners_detected == 2


# -- stale inputs ---------------------------------------------------------------------------


async def test_a_stale_heading_gives_no_wall() -> None:
    rig = Rig(fast())
    rig.heading = None
    rig.bus.publish(Topics.HEADING, HeadingReading(0.0, 90.0, "t"))
    await rig.clock.advance(1.5)  # older than sensor_max_age_s
    await rig.run(2.0)
    status = rig.mission.status(rig.clock.now())
    assert status.phase is Phase.APPROACH and status.wall == 0 and status.wall_distance_m is None


async def test_a_lost_heading_along_a_wall_keeps_following() -> None:
    rig = Rig(fast())
    rig.contour = (0, 0.1)
    await rig.run(5.0, lambda m: m.phase is Phase.FOLLOW)
    rig.heading = None
    await rig.run(8.0)
    assert rig.mission.phase is Phase.FOLLOW


async def test_a_stale_range_does_not_finish_the_approach() -> None:
    rig = Rig(fast())
    rig.range = None
    rig.bus.publish(Topics.PING1D, RangeReading(0.0, 0.65, 1.0))
    await rig.clock.advance(1.5)
    await rig.run(2.0)
    assert rig.mission.phase is Phase.APPROACH


async def test_a_stale_depth_does_not_count_as_surfaced() -> None:
    rig = Rig(fast())
    rig.depth = 2.0
    await rig.run(0.2)
    rig.mission.abort(rig.clock.now(), "operator abort")
    rig.depth = None
    rig.bus.publish(Topics.DEPTH, DepthReading(rig.clock.now(), 0.05, 0.0, 20.0, "t"))
    await rig.clock.advance(1.5)
    await rig.run(1.0)
    assert rig.mission.phase is Phase.SURFACE and not rig.mission.finished
    rig.depth = 0.05
    await rig.run(DT)
    assert rig.mission.finished


async def test_a_corner_label_older_than_two_seconds_does_not_turn() -> None:
    rig = Rig(fast())
    rig.contour = (0, 0.1)
    await rig.run(5.0, lambda m: m.phase is Phase.FOLLOW)
    await rig.run(6.0)
    rig.contour = None
    rig.bus.publish(Topics.CONTOUR, ContourClass(rig.clock.now(), 1, 0.9, 0.9))
    await rig.clock.advance(2.5)
    await rig.run(1.0)
    assert rig.mission.phase is Phase.FOLLOW


# -- timeouts -------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("timeouts", "reason"),
    [
        (MissionTimeouts(mission_s=6.0), "mission timeout"),
        (MissionTimeouts(approach_s=6.0), "approach timeout"),
    ],
)
@pytest.mark.parametrize("held", [False, True])
async def test_a_timeout_aborts_one_cycle_past_its_limit_held_time_not_counted(
    timeouts: MissionTimeouts, reason: str, held: bool
) -> None:
    rig = Rig(fast(timeouts=timeouts), dt=DT, start=3.0)  # the mission starts at t = 3 s
    rig.range = None  # the wall never shows up
    rig.depth = 2.0
    m = rig.mission
    await rig.run(2.0)
    if held:  # 4 s on hold from t = 5 s: the limit moves from t = 9 s to 13 s
        m.hold(rig.clock.now(), "operator")
        await rig.run(4.0)
        m.resume(rig.clock.now(), "operator")
    limit = 3.0 + 6.0 + (4.0 if held else 0.0)
    await rig.run(limit - rig.clock.now() + DT)  # the last cycle exactly at the limit
    assert not m.aborted and m.phase is Phase.APPROACH
    await rig.run(DT)
    status = m.status(rig.clock.now())
    assert status.aborted is True and status.reason == reason
    assert status.phase is Phase.SURFACE and not status.finished  # surfacing first
    await rig.run(1.0)
    assert m.phase is Phase.SURFACE
    rig.depth = 0.05
    await rig.run(DT)
    status = m.status(rig.clock.now())
    assert status.phase is Phase.FINISHED and status.finished and status.reason == reason
    requests = [rig.requests.poll(), rig.requests.poll()]
    assert [(r.action, r.reason) for r in requests if r] == [
        ("neutral", reason),
        ("disarm", reason),
    ]


async def test_a_surface_that_times_out_after_an_abort_still_finishes() -> None:
    rig = Rig(fast(timeouts=MissionTimeouts(approach_s=1.0, surface_s=2.0)), dt=DT)
    rig.range = None
    rig.depth = 2.0  # never comes up
    await rig.run(1.5)
    assert rig.mission.phase is Phase.SURFACE
    await rig.run(2.0)
    status = rig.mission.status(rig.clock.now())
    assert status.phase is Phase.FINISHED and status.finished and status.aborted
    assert status.reason == "approach timeout"
    assert [rig.requests.poll().action, rig.requests.poll().action] == ["neutral", "disarm"]


# -- the end ----------------------------------------------------------------------------------


async def test_a_completed_mission_says_so_stamped_at_its_last_cycle() -> None:
    rig = Rig(exact(circuits_per_depth=1, depths_m=(0.5,), surfaced_below_m=0.25), dt=DT)
    rig.depth = 0.5
    for _ in range(4):
        await rig.corner()
    m = rig.mission
    assert m.phase is Phase.SURFACE
    assert m.status(rig.clock.now()).corners_detected == 4
    rig.depth = 0.25  # exactly the limit: not yet surfaced
    await rig.run(2.0)
    assert m.phase is Phase.SURFACE
    rig.depth = 0.1875
    await rig.run(1.0, lambda mission: mission.finished)
    done_at = rig.clock.now()
    status = m.status(done_at)
    assert status.finished and status.aborted is False and status.reason == ""
    assert status.phase is Phase.FINISHED
    requests = [rig.requests.poll(), rig.requests.poll()]
    assert [(r.action, r.reason, r.stamp) for r in requests if r] == [
        ("neutral", "mission complete", done_at),
        ("disarm", "mission complete", done_at),
    ]
    published = []
    while rig.statuses.pending:
        published.append(rig.statuses.poll())
    assert published[-1].stamp == done_at and published[-1].finished
    # An abort after the end changes nothing: no second surfacing, no new requests.
    m.abort(done_at, "late abort")
    await rig.run(0.5)
    status = m.status(rig.clock.now())
    assert status.phase is Phase.FINISHED and status.aborted is False and status.reason == ""
    assert rig.requests.poll() is None


async def test_a_second_abort_while_surfacing_does_not_skip_the_surfacing() -> None:
    rig = Rig(fast())
    rig.depth = 2.0
    await rig.run(0.2)
    rig.mission.abort(rig.clock.now(), "operator abort")
    await rig.run(0.5)
    rig.mission.abort(rig.clock.now(), "second abort")
    status = rig.mission.status(rig.clock.now())
    assert status.phase is Phase.SURFACE and not status.finished
    assert status.reason == "operator abort"
