"""Mission edges the plan tests leave out, found by mutation testing (room ``mission``).

The failsafe and operator hooks (``hold``/``resume`` from several holders, ``abort``,
``restart``): the phase, the timeouts and the vehicle requests a user sees.
"""

from __future__ import annotations

from rovapp.behaviours.geometry import front_distance
from rovapp.messages import Topics
from rovapp.mission import Mission, MissionConfig, MissionTimeouts, Phase

from .scans import SECTOR, corner_ranges, scan, wall_ranges
from .test_mission import DT, Rig, fast


async def test_holds_stack_and_the_held_time_does_not_count_against_the_timeout() -> None:
    rig = Rig(fast(timeouts=MissionTimeouts(approach_s=3.0)))
    rig.range = None  # the wall never shows up: the approach would time out after 3 s
    await rig.run(2.0)
    m = rig.mission
    m.hold(rig.clock.now(), "safety")
    m.hold(rig.clock.now(), "operator")
    assert m.held and m.holders == frozenset({"safety", "operator"})
    await rig.run(5.0)  # held: neither the phase nor its timeout advance
    assert m.phase is Phase.APPROACH and not m.aborted
    m.resume(rig.clock.now(), "safety")  # the failsafe cleared, the operator's pause stays
    assert m.held and m.holders == frozenset({"operator"})
    await rig.run(0.5)
    assert not m.aborted
    m.resume(rig.clock.now(), "operator")
    assert not m.held and m.holders == frozenset()
    await rig.run(0.8)  # 2.0 s + 0.8 s of approach: still inside the 3 s
    assert not m.aborted
    await rig.run(0.5)
    status = m.status(rig.clock.now())
    assert status.aborted and status.reason == "approach timeout"


async def test_a_resume_without_a_hold_changes_nothing() -> None:
    rig = Rig(fast(timeouts=MissionTimeouts(approach_s=1.0)))
    rig.range = None
    await rig.run(0.5)
    rig.mission.resume(rig.clock.now(), "operator")
    await rig.run(0.6)
    assert rig.mission.aborted  # the timeout was not moved


async def test_a_resume_after_a_hold_restarts_settling() -> None:
    rig = Rig(fast())  # settle_s 0.5 at the wall distance
    await rig.run(0.3)
    rig.mission.hold(rig.clock.now())
    await rig.run(1.0)
    rig.mission.resume(rig.clock.now())
    await rig.run(0.3)  # settled 0.3 s before and 0.3 s after: not 0.5 s in a row
    assert rig.mission.phase is Phase.APPROACH
    await rig.run(0.5)
    assert rig.mission.phase is Phase.FOLLOW


async def test_abort_surfaces_then_finishes_with_its_reason() -> None:
    rig = Rig(fast())
    await rig.run(0.2)
    m = rig.mission
    m.hold(rig.clock.now(), "operator")
    m.abort(rig.clock.now(), "operator abort")
    assert not m.held and m.holders == frozenset()  # an abort ends every hold
    assert m.phase is Phase.SURFACE and m.aborted and not m.finished
    assert m.depth_ref_m == m.config.surface_depth_m and m.heading_target_deg is None
    m.abort(rig.clock.now(), "second abort")  # once only: the first reason stays
    rig.depth = 0.05
    await rig.run(0.2)
    status = m.status(rig.clock.now())
    assert status.finished and status.aborted and status.reason == "operator abort"
    requests = [rig.requests.poll(), rig.requests.poll()]
    assert [(r.action, r.reason) for r in requests if r] == [
        ("neutral", "operator abort"),
        ("disarm", "operator abort"),
    ]
    m.hold(rig.clock.now(), "safety")  # a finished mission cannot be held
    assert not m.held


async def test_restart_goes_back_to_the_first_phase_and_keeps_the_holds() -> None:
    rig = Rig(fast(timeouts=MissionTimeouts(approach_s=1.0)))
    rig.range = None
    await rig.run(1.5)
    m = rig.mission
    assert m.aborted
    m.hold(rig.clock.now(), "operator")  # STOP: the operator holds
    m.abort(rig.clock.now(), "ignored")
    m.restart()
    m.hold(rig.clock.now(), "operator")
    status = m.status(rig.clock.now())
    assert status.phase is Phase.APPROACH and not status.aborted and status.reason == ""
    assert status.circuits_completed == 0 and not status.finished
    assert m.held and m.holders == frozenset({"operator"})
    m.restart()
    assert m.held and m.holders == frozenset({"operator"})  # kept across the restart
    acquiring = Mission(MissionConfig(), rig.bus)
    acquiring.restart()
    assert acquiring.phase is Phase.SCAN


async def _following(rig: Rig) -> None:
    rig.contour = (0, 0.1)  # the classifier keeps saying "wall"
    await rig.run(3.0, lambda m: m.phase is Phase.FOLLOW)
    assert rig.mission.phase is Phase.FOLLOW
    await rig.run(5.0)  # past min_wall_time_s


async def test_the_front_net_needs_two_short_scans_in_a_row() -> None:
    rig = Rig(fast())
    await _following(rig)
    rig.ranges = wall_ranges(0.8)
    await rig.run(0.5)
    for _ in range(2):  # two single short scans, each followed by normal ones
        rig.ranges = corner_ranges(0.8, 0.25)
        await rig.run(DT)
        rig.ranges = wall_ranges(0.8)
        await rig.run(0.5)
        assert rig.mission.phase is Phase.FOLLOW
    rig.ranges = corner_ranges(0.8, 0.25)
    await rig.run(DT)
    assert rig.mission.phase is Phase.FOLLOW
    await rig.run(DT)  # the second in a row
    assert rig.mission.phase is Phase.TURN
    assert rig.mission.status(rig.clock.now()).corners_forced == 1


async def test_one_short_scan_read_in_several_cycles_is_one_scan() -> None:
    rig = Rig(fast())
    await _following(rig)
    rig.bus.publish(Topics.SONAR, scan(rig.clock.now(), corner_ranges(0.8, 0.25)))
    rig.ranges = None  # no newer scan: the mission reads the same one again each cycle
    await rig.run(1.0)
    assert rig.mission.phase is Phase.FOLLOW


async def test_without_sonar_the_front_net_never_turns() -> None:
    rig = Rig(fast())
    await _following(rig)
    await rig.run(5.0)
    assert rig.mission.phase is Phase.FOLLOW


async def test_a_wall_exactly_front_stop_m_ahead_is_not_yet_too_close() -> None:
    ranges = corner_ranges(0.8, 0.3)
    ahead = front_distance(SECTOR, ranges)
    assert ahead is not None
    rig = Rig(fast(front_stop_m=ahead))
    await _following(rig)
    rig.ranges = ranges
    await rig.run(1.0)
    assert rig.mission.phase is Phase.FOLLOW


async def test_circuits_and_depth_legs_are_counted_in_the_status() -> None:
    cfg = fast(circuits_per_depth=2, depths_m=(0.5, 1.0, 1.5))
    rig = Rig(cfg)
    rig.depth = 0.5
    statuses = []
    for leg, depth in enumerate((0.5, 1.0, 1.5)):
        for _ in range(8):  # two circuits of four walls at this depth
            await rig.corner()
            statuses.append(rig.mission.status(rig.clock.now()))
        if leg < 2:
            assert rig.mission.phase is Phase.DEPTH_CHANGE
            rig.depth = depth + 0.5
            await rig.run(2.0)
            assert rig.mission.phase is Phase.FOLLOW
    assert rig.mission.phase is Phase.SURFACE
    first = statuses[3]  # after the first circuit: on with the second at the same depth
    assert (first.circuits_completed, first.walls_in_circuit, first.phase) == (1, 0, Phase.FOLLOW)
    assert (first.depth_index, first.depth_ref_m, first.circuits_planned) == (0, 0.5, 6)
    assert first.wall_distance_m == cfg.wall_distance_m[first.wall]
    assert [s.walls_in_circuit for s in statuses[:4]] == [1, 2, 3, 0]
    second_leg = statuses[11]
    assert (second_leg.depth_index, second_leg.depth_ref_m) == (1, 1.0)
    last = statuses[-1]
    assert (last.circuits_completed, last.depth_index) == (6, 2)
    assert last.stamp == rig.clock.now()


async def test_front_stop_m_zero_switches_the_front_net_off() -> None:
    rig = Rig(fast(front_stop_m=0.0))
    await _following(rig)
    rig.ranges = corner_ranges(0.8, 0.1)  # a wall right ahead: only the classifier may turn
    await rig.run(2.0)
    assert rig.mission.phase is Phase.FOLLOW
    assert rig.mission.status(rig.clock.now()).corners_forced == 0
