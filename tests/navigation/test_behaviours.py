"""Behaviour plugins: registration, lifecycle, starvation, command signs, contour smoothing."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pydantic import ValidationError

from rovapp.behaviours.contour import ContourBehaviour, ContourConfig
from rovapp.behaviours.cruise import CruiseBehaviour, CruiseConfig
from rovapp.behaviours.depth import DepthBehaviour, DepthConfig
from rovapp.behaviours.edge import EdgeBehaviour, EdgeConfig
from rovapp.behaviours.geometric import GeometricContourModel
from rovapp.behaviours.geometry import fit_wall
from rovapp.behaviours.heading import HeadingBehaviour, HeadingConfig
from rovapp.behaviours.references import StaticReferences, WallSide
from rovapp.bus import Bus
from rovapp.clock import VirtualClock
from rovapp.errors import PluginError
from rovapp.messages import (
    ContourClass,
    DepthReading,
    Dof,
    HeadingReading,
    RangeReading,
    Topics,
)
from rovapp.plugins import Lifecycle, PluginContext, PluginKind, PluginRegistry

from .scans import SECTOR, corner_ranges, scan, wall_ranges


@pytest.fixture
def clock() -> VirtualClock:
    return VirtualClock()


@pytest.fixture
def bus(clock: VirtualClock) -> Bus:
    return Bus(clock)


def ctx(bus: Bus, clock: VirtualClock, refs: object, name: str = "b", **services) -> PluginContext:
    return PluginContext(name, bus, clock, services={"mission": refs, **services})


def test_builtins_are_registered_through_entry_points() -> None:
    registry = PluginRegistry.discover()
    names = registry.names(PluginKind.BEHAVIOUR)
    assert {"heading", "depth", "edge", "cruise", "contour"} <= set(names)
    assert registry.get(PluginKind.BEHAVIOUR, "edge").factory is EdgeBehaviour
    with pytest.raises(ValidationError):
        EdgeConfig.model_validate({"min_confidance": 0.3})  # typo must fail


def test_missing_mission_service_is_a_plugin_error(bus: Bus, clock: VirtualClock) -> None:
    with pytest.raises(PluginError, match="mission"):
        DepthBehaviour(DepthConfig(), PluginContext("depth", bus, clock))


@pytest.mark.parametrize("theta", [-20.0, -5.0, 0.0, 3.0, 12.0])
@pytest.mark.parametrize("side", list(WallSide))
def test_wall_fit_recovers_the_wall_angle(theta: float, side: WallSide) -> None:
    fit = fit_wall(SECTOR, wall_ranges(0.8, theta, side), side)
    assert fit is not None
    assert fit.theta_deg == pytest.approx(theta, abs=1e-6)
    assert fit.distance_m == pytest.approx(0.8, abs=1e-6)
    assert fit.used == 5


def test_wall_fit_drops_the_forward_beams_at_a_corner() -> None:
    ranges = corner_ranges(0.8, 0.3)  # the two most forward beams hit the front wall
    fit = fit_wall(SECTOR, ranges, WallSide.PORT, max_rms_m=0.01)
    assert fit is not None and fit.used == 3
    assert fit.theta_deg == pytest.approx(0.0, abs=1e-6)
    assert fit_wall(SECTOR, (0.8, math.nan, math.nan, math.nan, 1.0), WallSide.PORT) is None


async def test_heading_lifecycle_and_starvation(bus: Bus, clock: VirtualClock) -> None:
    refs = StaticReferences(heading_target_deg=30.0)
    b = HeadingBehaviour(HeadingConfig(), ctx(bus, clock, refs, "heading"))
    assert b.state is Lifecycle.CONFIGURED and b.step(0.0) is None
    b.activate()
    assert b.step(0.0) is None  # no compass yet
    bus.publish(Topics.HEADING, HeadingReading(0.0, 10.0, "test"))
    cmd = b.step(0.0)
    assert cmd is not None and cmd.command[Dof.YAW] > 0  # target is clockwise
    assert b.error == pytest.approx(20.0)
    await clock.advance(1.0)  # compass now stale (0.5 s)
    assert b.step(clock.now()) is None
    assert b.error is None
    bus.publish(Topics.HEADING, HeadingReading(clock.now(), 50.0, "test"))
    cmd = b.step(clock.now())
    assert cmd is not None and cmd.command[Dof.YAW] < 0
    b.deactivate()
    assert b.step(clock.now()) is None and b.state is Lifecycle.INACTIVE


async def test_heading_wraps_through_north(bus: Bus, clock: VirtualClock) -> None:
    refs = StaticReferences(heading_target_deg=5.0)
    b = HeadingBehaviour(HeadingConfig(), ctx(bus, clock, refs))
    b.activate()
    bus.publish(Topics.HEADING, HeadingReading(0.0, 355.0, "test"))
    cmd = b.step(0.0)
    assert b.error == pytest.approx(10.0)
    assert cmd is not None and cmd.command[Dof.YAW] > 0


async def test_heading_follows_the_wall_from_the_sonar(bus: Bus, clock: VirtualClock) -> None:
    refs = StaticReferences()  # no explicit heading: parallel to the wall
    b = HeadingBehaviour(HeadingConfig(), ctx(bus, clock, refs))
    b.activate()
    bus.publish(Topics.HEADING, HeadingReading(0.0, 90.0, "test"))
    assert b.step(0.0) is None  # no scan yet: starved
    # The wall runs 8° clockwise of the bow: β_ref = 98°, turn clockwise.
    bus.publish(Topics.SONAR, scan(0.0, wall_ranges(0.8, 8.0)))
    cmd = b.step(0.0)
    assert b.reference_deg == pytest.approx(98.0)
    assert cmd is not None and cmd.command[Dof.YAW] > 0
    # The reference is held between scans; the error follows the compass.
    await clock.advance(0.05)
    bus.publish(Topics.HEADING, HeadingReading(clock.now(), 97.0, "test"))
    b.step(clock.now())
    assert b.error == pytest.approx(1.0)
    # A corner classification freezes the reference: a corner scan cannot pull it away.
    bus.publish(Topics.CONTOUR, ContourClass(clock.now(), 1, 0.9, 0.9))
    bus.publish(Topics.SONAR, scan(clock.now(), wall_ranges(0.8, -10.0)))
    b.step(clock.now())
    assert b.reference_deg == pytest.approx(98.0)
    # Without a usable scan for longer than the staleness limit the behaviour starves.
    await clock.advance(2.5)
    bus.publish(Topics.HEADING, HeadingReading(clock.now(), 97.0, "test"))
    assert b.step(clock.now()) is None


async def test_depth_signs_and_invalid_readings(bus: Bus, clock: VirtualClock) -> None:
    refs = StaticReferences(depth_ref_m=2.0)
    b = DepthBehaviour(DepthConfig(), ctx(bus, clock, refs))
    b.activate()
    bus.publish(Topics.DEPTH, DepthReading(0.0, 1.0, 1.1e5, 20.0, "test"))
    cmd = b.step(0.0)
    assert cmd is not None and cmd.command[Dof.HEAVE] > 0  # deeper target: heave down
    await clock.advance(0.05)
    bus.publish(Topics.DEPTH, DepthReading(clock.now(), math.nan, 0.0, 20.0, "test"))
    assert b.step(clock.now()) is None


@pytest.mark.parametrize(("side", "sign"), [(WallSide.PORT, 1.0), (WallSide.STARBOARD, -1.0)])
async def test_edge_moves_away_from_a_close_wall(
    bus: Bus, clock: VirtualClock, side: WallSide, sign: float
) -> None:
    refs = StaticReferences(wall_distance_m=0.65, wall_side=side)
    b = EdgeBehaviour(EdgeConfig(), ctx(bus, clock, refs))
    b.activate()
    bus.publish(Topics.PING1D, RangeReading(0.0, 0.5, 1.0))
    cmd = b.step(0.0)
    assert cmd is not None and b.source == "ping1d"
    assert math.copysign(1.0, cmd.command[Dof.SWAY]) == sign
    refs.wall_distance_m = None  # the mission holds no wall (turning)
    assert b.step(0.0) is None


async def test_edge_falls_back_to_the_sonar(bus: Bus, clock: VirtualClock) -> None:
    refs = StaticReferences(wall_distance_m=0.65)
    cfg = EdgeConfig()
    b = EdgeBehaviour(cfg, ctx(bus, clock, refs))
    b.activate()
    bus.publish(Topics.PING1D, RangeReading(0.0, 0.0, 0.0))  # blind zone: invalid
    assert b.step(0.0) is None
    bus.publish(Topics.SONAR, scan(0.0, wall_ranges(0.5)))
    cmd = b.step(0.0)
    assert cmd is not None and b.source == "sonar"
    assert b.error == pytest.approx(0.65 - (0.5 - cfg.sonar_minus_ping_m))
    strict = EdgeBehaviour(EdgeConfig(sonar_fallback=False), ctx(bus, clock, refs, "e2"))
    strict.activate()
    assert strict.step(0.0) is None


async def test_cruise_clamps_the_mission_surge_and_never_runs_blind(
    bus: Bus, clock: VirtualClock
) -> None:
    refs = StaticReferences(surge_command=0.9)
    b = CruiseBehaviour(CruiseConfig(max_surge=0.3), ctx(bus, clock, refs))
    b.activate()
    assert b.step(0.0) is None  # nothing seen yet
    bus.publish(Topics.HEADING, HeadingReading(0.0, 90.0, "test"))
    bus.publish(Topics.PING1D, RangeReading(0.0, 0.65, 1.0))
    cmd = b.step(0.0)
    assert cmd is not None and cmd.command == {Dof.SURGE: 0.3}
    await clock.advance(0.4)
    bus.publish(Topics.SONAR, scan(clock.now(), wall_ranges(0.8)))
    await clock.advance(0.3)  # Ping1D stale, sonar fresh: still sees the wall
    bus.publish(Topics.HEADING, HeadingReading(clock.now(), 90.0, "test"))
    assert b.step(clock.now()) is not None
    await clock.advance(0.3)  # compass stale
    assert b.step(clock.now()) is None


def test_geometric_model_separates_walls_and_corners() -> None:
    model = GeometricContourModel(SECTOR)
    walls = [wall_ranges(d, t) for d in (0.5, 0.65, 1.5) for t in (-4.0, 0.0, 4.0)]
    # Front walls well inside the forward beam's reach (d·tan 32°).
    corners = [corner_ranges(d, f * d) for d in (0.5, 0.65, 1.5) for f in (0.2, 0.4)]
    p_wall = model.predict_proba(np.array(walls))[:, 1]
    p_corner = model.predict_proba(np.array(corners))[:, 1]
    assert np.all(p_wall < 0.5) and np.all(p_corner > 0.5)
    assert np.allclose(model.predict_proba(np.array(walls)).sum(axis=1), 1.0)


async def test_contour_moving_average_over_four_scans(bus: Bus, clock: VirtualClock) -> None:
    b = ContourBehaviour(ContourConfig(model="geometric"), ctx(bus, clock, None, "contour"))
    out = bus.queue(Topics.CONTOUR, "test")
    b.activate()
    with pytest.raises(PluginError, match="prepare"):
        b.step(0.0)
    b.prepare()
    labels, probs = [], []
    for i, ranges in enumerate([wall_ranges(0.65)] * 4 + [corner_ranges(0.65, 0.2)] * 4):
        t = 0.25 * i
        await clock.advance_to(t)
        bus.publish(Topics.SONAR, scan(t, ranges))
        assert b.step(t) is None  # commands no DOF
        b.step(t)  # the same scan is classified once
        msg = out.poll()
        assert msg is not None and out.poll() is None
        labels.append(msg.label)
        probs.append(msg.corner_probability)
    # The moving average over n_s = 4 scans rises in quarters after the corner appears.
    assert probs[4:] == pytest.approx([0.25, 0.5, 0.75, 1.0], abs=0.03)
    assert labels[:5] == [0, 0, 0, 0, 0] and labels[6:] == [1, 1]
    assert b.classified == 8


async def test_contour_stale_and_invalid_scans(bus: Bus, clock: VirtualClock) -> None:
    b = ContourBehaviour(ContourConfig(model="geometric"), ctx(bus, clock, None, "contour"))
    out = bus.queue(Topics.CONTOUR, "test")
    b.prepare()
    b.activate()
    bus.publish(Topics.SONAR, scan(0.0, (0.6, math.nan, 0.7, 0.7, 0.8)))
    b.step(0.0)
    assert out.poll() is None and b.rejected == 1
    await clock.advance(0.25)
    bus.publish(Topics.SONAR, scan(clock.now(), wall_ranges(0.65)))
    b.step(clock.now())
    assert out.poll() is not None and b.error is not None
    await clock.advance(3.0)
    assert b.step(clock.now()) is None and out.poll() is None  # stale: nothing published
    assert b.error is None  # and the arbiter no longer sees the old probability


class _ConstantModel:
    """A loaded model stand-in: always the same corner probability."""

    def __init__(self, p: float) -> None:
        self.p = p

    def predict_proba(self, X):
        n = np.asarray(X).shape[0]
        return np.column_stack([np.full(n, 1 - self.p), np.full(n, self.p)])


async def test_contour_uses_the_model_loader_service(bus: Bus, clock: VirtualClock) -> None:
    seen = []

    def loader(path):
        seen.append(path)
        return _ConstantModel(0.9)

    cfg = ContourConfig(model="models/fit2felm.json")
    b = ContourBehaviour(cfg, ctx(bus, clock, None, "contour", model_loader=loader))
    b.prepare()
    b.activate()
    out = bus.queue(Topics.CONTOUR, "test")
    bus.publish(Topics.SONAR, scan(0.0, wall_ranges(0.65)))
    b.step(0.0)
    msg = out.poll()
    assert str(seen[0]) == "models/fit2felm.json"
    assert msg is not None and msg.label == 1 and msg.confidence == pytest.approx(0.9)

    def broken(path):
        raise OSError("no such file")

    bad = ContourBehaviour(cfg, ctx(bus, clock, None, "c2", model_loader=broken))
    with pytest.raises(PluginError, match="cannot load model"):
        bad.prepare()


async def test_contour_with_a_trained_fit2felm_model_file(
    bus: Bus, clock: VirtualClock, tmp_path
) -> None:
    from rovapp.classifier import FIT2FELMClassifier, feature_name, save_model

    rng = np.random.default_rng(0)
    walls = [wall_ranges(d, t) for d in rng.uniform(0.5, 1.2, 40) for t in (-3.0, 0.0, 3.0)]
    corners = [corner_ranges(d, f * d) for d in rng.uniform(0.5, 1.2, 40) for f in (0.2, 0.4, 0.5)]
    X = np.array(walls + corners) * rng.normal(1.0, 0.005, (len(walls) + len(corners), 5))
    y = np.array([0] * len(walls) + [1] * len(corners))
    est = FIT2FELMClassifier(random_state=0).fit(X, y)
    path = tmp_path / "contour.json"
    save_model(
        path,
        est.model_,
        estimator="FIT2FELMClassifier",
        feature_names=[feature_name(a) for a in SECTOR],
        angles_deg=SECTOR,
    )
    b = ContourBehaviour(ContourConfig(model=str(path)), ctx(bus, clock, None, "contour"))
    b.prepare()  # the default loader: rovapp.classifier.load_model
    b.activate()
    out = bus.queue(Topics.CONTOUR, "test")
    labels = []
    for i, ranges in enumerate([wall_ranges(0.7)] * 4 + [corner_ranges(0.7, 0.2)] * 4):
        t = 0.25 * i
        await clock.advance_to(t)
        bus.publish(Topics.SONAR, scan(t, ranges))
        b.step(t)
        labels.append(out.poll().label)
    assert labels[:4] == [0, 0, 0, 0] and labels[-1] == 1
