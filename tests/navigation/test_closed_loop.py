"""Closed loop in lockstep against the simulator: follow a wall, take a corner, no collision."""

from __future__ import annotations

import math

from rovapp.control import NavigationConfig
from rovapp.mission import MissionConfig, Phase
from rovapp.sim.config import StartPose

from .lockstep import build, run

#: Ping1D transducer 0.17 m to port of the sonar, which is on the centre line (sim default).
PING_OFFSET_M = 0.17


def follow_errors(trace, d_w: float, settle_s: float = 3.0) -> list[float]:
    """Truth wall-distance errors while following a wall, after each FOLLOW has settled."""
    out, since = [], None
    for t, phase, dist in zip(trace.t, trace.phase, trace.wall_distance, strict=True):
        if phase != Phase.FOLLOW.value:
            since = None
            continue
        since = t if since is None else since
        if t - since >= settle_s and math.isfinite(dist):
            out.append(dist - PING_OFFSET_M - d_w)
    return out


def rmse(values: list[float]) -> float:
    return math.sqrt(sum(v * v for v in values) / len(values))


async def test_follows_a_wall_and_turns_the_corner() -> None:
    nav = NavigationConfig(mission=MissionConfig(acquire=False, depths_m=(1.0,)))
    # On wall 4 (west), heading north, a little off d_w: the corner with wall 1 is ahead.
    sim, bus, clock, loop = build(
        StartPose(x_m=0.8, y_m=0.9, depth_m=0.8, yaw_deg=4.0), seed=3, navigation=nav
    )
    marks: dict[str, float] = {}

    def on_wall_1_for_a_while(loop) -> bool:
        s = loop.mission.status(clock.now())
        if s.wall == 1 and s.phase is Phase.FOLLOW:
            marks.setdefault("wall1", clock.now())
        return clock.now() - marks.get("wall1", math.inf) > 8.0

    trace = await run(sim, bus, clock, loop, 60.0, until=on_wall_1_for_a_while)
    status = loop.mission.status(clock.now())
    assert "wall1" in marks, "never reached wall 1"
    assert sim.state.collisions == 0
    assert status.corners_detected == 1  # by the contour classification, not the safety net
    assert status.corners_forced == 0
    assert trace.wall[0] == 4 and trace.wall[-1] == 1
    assert Phase.TURN.value in trace.phase
    # Heading east along wall 1.
    assert abs(math.remainder(trace.yaw_deg[-1] - 90.0, 360.0)) < 10.0
    errors = follow_errors(trace, 0.65)
    assert len(errors) > 50
    assert rmse(errors) < 0.05
    # The depth sensor sits above the body origin the trace records.
    sensor_z = sim.config.sensors.bar30.position_m[2]
    depth_errors = [z + sensor_z - 1.0 for z, t in zip(trace.z, trace.t, strict=True) if t > 15]
    assert rmse(depth_errors) < 0.05


async def test_acquires_the_nearest_wall_from_a_random_pose() -> None:
    nav = NavigationConfig(mission=MissionConfig(depths_m=(1.0,)))
    sim, bus, clock, loop = build(
        StartPose(x_m=1.5, y_m=1.1, depth_m=1.3, yaw_deg=-130.0), seed=5, navigation=nav
    )

    def following(loop) -> bool:
        return loop.mission.phase is Phase.FOLLOW

    trace = await run(sim, bus, clock, loop, 60.0, until=following)
    assert trace.phase[0] == Phase.SCAN.value
    assert trace.phase[-1] == Phase.FOLLOW.value
    assert sim.state.collisions == 0
    # From (1.5, 1.1) the nearest wall is wall 1 (north, x = 2.5: 1.0 m away).
    assert trace.wall[-1] == 1
    assert abs(trace.wall_distance[-1] - PING_OFFSET_M - 0.65) < 0.1
