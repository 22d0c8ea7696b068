"""Edge-distance behaviour: hold d_w from the followed wall with the sway command.

d_c is the Ping1D's distance (its beam is perpendicular to the followed wall);
e = d_w − d_c (positive = too close) and the sway command moves away from the wall for positive
e. When the Ping1D reading is invalid — low confidence, or inside its blind zone just after a
corner turn — the perpendicular (180°) beam of the scanning sonar may stand in, corrected by the
mounting offset between the two transducers.
"""

from __future__ import annotations

import math

from pydantic import Field

from rovapp.behaviours.base import BehaviourBase
from rovapp.fuzzy.controllers import ControllerConfig, IT2FuzzyPDConfig, build_controller
from rovapp.messages import BehaviourCommand, Dof, Topics
from rovapp.models import StrictModel
from rovapp.plugins import PluginContext

__all__ = ["EdgeBehaviour", "EdgeConfig"]


class EdgeConfig(StrictModel):
    """``[behaviours.edge]``."""

    controller: ControllerConfig = Field(
        default_factory=lambda: IT2FuzzyPDConfig(
            ge=1.0, gde=37.0, gu=0.62, output_mode="positional"
        ),
        description="sway controller; error in metres",
    )
    max_age_s: float = Field(0.5, gt=0, le=10, description="Ping1D staleness limit")
    min_confidence: float = Field(0.5, ge=0, le=1, description="lower confidence is invalid")
    min_range_m: float = Field(
        0.5,
        ge=0,
        le=5,
        description="shorter readings are invalid (the Ping's published minimum range: 0.5 m)",
    )
    max_range_m: float = Field(30.0, gt=0, le=100, description="longer readings are invalid")
    sonar_fallback: bool = Field(True, description="use the sonar's 180° beam when Ping1D fails")
    sonar_max_age_s: float = Field(
        0.6, gt=0, le=30, description="sonar staleness limit (fallback; two 4 Hz scans)"
    )
    sonar_minus_ping_m: float = Field(
        0.17, ge=-2, le=2, description="sonar 180° range minus Ping1D range at the same pose"
    )
    nominal_dt_s: float = Field(0.05, gt=0, le=2, description="dt of the first step")


class EdgeBehaviour(BehaviourBase):
    """Sway behaviour of the HNS."""

    Config = EdgeConfig
    dofs = frozenset({Dof.SWAY})

    def __init__(self, config: EdgeConfig, ctx: PluginContext) -> None:
        super().__init__(config, ctx)
        self._controller = build_controller(config.controller)
        self._controllers = [self._controller]
        self._ping = self.latest(Topics.PING1D)
        self._sonar = self.latest(Topics.SONAR)
        #: Which sensor the last step used: "ping1d", "sonar" or None.
        self.source: str | None = None

    def _distance(self, now: float) -> tuple[float, float] | None:
        cfg: EdgeConfig = self.config
        ping = self.fresh(Topics.PING1D, self._ping, now, cfg.max_age_s)
        if (
            ping is not None
            and ping.confidence >= cfg.min_confidence
            and math.isfinite(ping.distance_m)
            and cfg.min_range_m <= ping.distance_m <= cfg.max_range_m
        ):
            self.source = "ping1d"
            return ping.distance_m, ping.stamp
        if not cfg.sonar_fallback:
            return None
        scan = self.fresh(Topics.SONAR, self._sonar, now, cfg.sonar_max_age_s)
        if scan is None:
            return None
        for angle, rng in zip(scan.angles_deg, scan.ranges_m, strict=True):
            if abs(angle - 180.0) < 1e-6 and math.isfinite(rng) and rng > 0:
                self.source = "sonar"
                return rng - cfg.sonar_minus_ping_m, scan.stamp
        return None

    def compute(self, now: float) -> BehaviourCommand | None:
        """Sway to hold the wall distance from a fresh Ping1D (or sonar) range."""
        cfg: EdgeConfig = self.config
        target = self.mission.wall_distance_m
        self.source = None
        if target is None:
            return None
        measured = self._distance(now)
        if measured is None:
            return None
        distance, stamp = measured
        error = target - distance
        self.error = error
        u = self._update(self._controller, error, stamp, cfg.nominal_dt_s)
        return BehaviourCommand(stamp, self.name, {Dof.SWAY: self.mission.wall_side.away * u})
