"""The obstacle-avoidance behaviour, fed readings on a real bus with a virtual clock."""

from __future__ import annotations

from dataclasses import dataclass

import pytest
from pydantic import ValidationError
from rovapp_obstacle_avoidance import AvoidState, ObstacleAvoidance, ObstacleAvoidanceConfig

from rovapp.bus import Bus, Topic
from rovapp.clock import VirtualClock
from rovapp.messages import DepthReading, Dof, RangeReading, Topics
from rovapp.plugins import Lifecycle, PluginContext, PluginKind, PluginRegistry

FORWARD = Topic("sensors.ping1d_forward", RangeReading)
DT = 0.1


@dataclass
class Cruise:
    """The one mission reference the behaviour reads."""

    surge_command: float = 0.077


class Rig:
    def __init__(self, clock: VirtualClock, **config: float) -> None:
        self.clock = clock
        self.bus = Bus(clock)
        self.mission = Cruise()
        ctx = PluginContext("obstacle", self.bus, clock, services={"mission": self.mission})
        self.behaviour = ObstacleAvoidance(ObstacleAvoidanceConfig(**config), ctx)
        self.behaviour.activate()
        self.depth = 2.0

    async def tick(self, distance: float | None, *, depth: bool = True) -> object:
        await self.clock.advance(DT)
        now = self.clock.now()
        if distance is not None:
            self.bus.publish(FORWARD, RangeReading(now, distance, 0.9, "ping1d_forward"))
        if depth:
            self.bus.publish(Topics.DEPTH, DepthReading(now, self.depth, 0.0, 20.0, "bar30"))
        return self.behaviour.step(now)


@pytest.fixture
def rig() -> Rig:
    return Rig(VirtualClock())


def test_registered_through_its_entry_point() -> None:
    info = PluginRegistry.discover().get(PluginKind.BEHAVIOUR, "obstacle_avoidance")
    assert info.factory is ObstacleAvoidance
    assert info.distribution == "rovapp-obstacle-avoidance"
    with pytest.raises(ValidationError):
        ObstacleAvoidanceConfig.model_validate({"trigger": 1.0})  # typo: forbidden


async def test_inactive_or_starved_emits_nothing(rig: Rig) -> None:
    assert rig.behaviour.error is None  # nothing known before the first step
    assert await rig.tick(None) is None
    assert rig.behaviour.error == 0.0  # starved, but no avoidance in progress
    rig.behaviour.deactivate()
    assert rig.behaviour.state is Lifecycle.INACTIVE
    assert rig.behaviour.error is None
    assert await rig.tick(3.0) is None
    rig.behaviour.activate()
    await rig.tick(3.0)
    for _ in range(6):  # 0.6 s without a forward range: older than max_age_s
        command = await rig.tick(None)
    assert command is None
    assert rig.behaviour.error == 0.0
    await rig.tick(0.9 * 0.9, depth=True)
    assert rig.behaviour.avoid_state is AvoidState.CLIMB
    for _ in range(6):  # starved mid-avoidance: nothing emitted, still "near" for the arbiter
        command = await rig.tick(None)
    assert command is None
    assert rig.behaviour.error == 1.0


async def test_clear_path_moves_nothing(rig: Rig) -> None:
    command = await rig.tick(3.0)
    assert command is not None
    assert command.command == {}
    assert rig.behaviour.error == 0.0


async def test_climbs_over_then_passes_then_hands_back(rig: Rig) -> None:
    first = await rig.tick(0.8)
    assert rig.behaviour.avoid_state is AvoidState.CLIMB
    assert rig.behaviour.error == 1.0
    assert first.command[Dof.SURGE] < 0
    assert first.command[Dof.HEAVE] < 0
    for _ in range(12):  # past brake_s: hold still, keep climbing while it is in the beam
        command = await rig.tick(0.7)
        rig.depth -= 0.05
    assert command.command == {Dof.SURGE: 0.0, Dof.HEAVE: -0.5}
    await rig.tick(3.5)  # the beam passes over it and sees the far wall: the range jumps
    assert rig.behaviour.avoid_state is AvoidState.CLIMB  # the margin is still to climb
    rig.depth -= 0.3
    await rig.tick(3.5)
    assert rig.behaviour.avoid_state is AvoidState.PASS
    command = await rig.tick(3.5)
    assert command.command == {Dof.SURGE: 0.077, Dof.HEAVE: 0.0}
    # It must travel the obstacle's range (0.7 m) + pass_extra_m (0.9 m): the far wall's
    # range tells how far it went.
    await rig.tick(3.5 - 1.5)
    assert rig.behaviour.avoid_state is AvoidState.PASS
    command = await rig.tick(3.5 - 1.65)
    assert rig.behaviour.avoid_state is AvoidState.CLEAR
    assert command.command == {}
    assert rig.behaviour.error == 0.0


async def test_passing_ends_after_pass_s_without_progress(rig: Rig) -> None:
    await rig.tick(0.8)
    rig.depth = 1.4
    await rig.tick(5.0)
    rig.depth = 0.7  # the margin is cut short by max_climb_m: best effort, pass anyway
    await rig.tick(5.0)
    assert rig.behaviour.avoid_state is AvoidState.PASS
    for _ in range(399):  # 39.9 s at the same range: no progress
        await rig.tick(5.0)
    assert rig.behaviour.avoid_state is AvoidState.PASS
    await rig.tick(5.0)
    assert rig.behaviour.avoid_state is AvoidState.CLEAR


async def test_no_trigger_unless_cruising(rig: Rig) -> None:
    rig.mission.surge_command = -0.1  # braking for a corner: the next wall is expected ahead
    await rig.tick(0.6)
    assert rig.behaviour.avoid_state is AvoidState.CLEAR


async def test_gives_up_on_a_wall_and_ignores_it_until_it_opens(rig: Rig) -> None:
    await rig.tick(0.8)
    while rig.behaviour.avoid_state is AvoidState.CLIMB:
        rig.depth -= 0.1
        command = await rig.tick(0.75)  # never clears: a wall
        assert rig.depth > 0.5, "climbed more than max_climb_m"
    assert rig.behaviour.ignoring
    assert command.command == {}
    assert 0.7 < rig.depth < 0.9  # gave up 1.2 m above where it started
    rig.depth = 2.0
    await rig.tick(0.7)
    assert rig.behaviour.avoid_state is AvoidState.CLEAR  # still ignored
    await rig.tick(2.0)  # the mission turned: open water ahead
    assert not rig.behaviour.ignoring
    await rig.tick(0.8)
    assert rig.behaviour.avoid_state is AvoidState.CLIMB


async def test_stale_depth_while_climbing_starves_and_deactivate_resets(rig: Rig) -> None:
    await rig.tick(0.8)
    for _ in range(6):
        command = await rig.tick(0.8, depth=False)
    assert command is None
    assert rig.behaviour.error == 1.0
    rig.behaviour.deactivate()
    assert rig.behaviour.avoid_state is AvoidState.CLEAR
    assert rig.behaviour.error is None
