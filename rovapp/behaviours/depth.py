"""Depth behaviour: hold the mission's d_ref; e = d_ref − d_ROV (m), heave command (+ = down)."""

from __future__ import annotations

import math

from pydantic import Field

from rovapp.behaviours.base import BehaviourBase
from rovapp.fuzzy.controllers import ControllerConfig, IT2FuzzyPDConfig, build_controller
from rovapp.messages import BehaviourCommand, Dof, Topics
from rovapp.models import StrictModel
from rovapp.plugins import PluginContext

__all__ = ["DepthBehaviour", "DepthConfig"]


class DepthConfig(StrictModel):
    """``[behaviours.depth]``."""

    controller: ControllerConfig = Field(
        default_factory=lambda: IT2FuzzyPDConfig(ge=1.0, gde=32.0, gu=0.05),
        description="heave controller; error in metres",
    )
    max_age_s: float = Field(0.5, gt=0, le=10, description="depth staleness limit")
    max_depth_m: float = Field(
        100.0, gt=0, le=1000, description="readings beyond this are invalid (sensor fault)"
    )
    nominal_dt_s: float = Field(0.05, gt=0, le=2, description="dt of the first step")


class DepthBehaviour(BehaviourBase):
    """Heave behaviour of the HNS."""

    Config = DepthConfig
    dofs = frozenset({Dof.HEAVE})

    def __init__(self, config: DepthConfig, ctx: PluginContext) -> None:
        super().__init__(config, ctx)
        self._controller = build_controller(config.controller)
        self._controllers = [self._controller]
        self._depth = self.latest(Topics.DEPTH)

    def compute(self, now: float) -> BehaviourCommand | None:
        """Heave toward the mission's depth reference from a fresh depth reading."""
        cfg: DepthConfig = self.config
        reading = self.fresh(Topics.DEPTH, self._depth, now, cfg.max_age_s)
        if reading is None:
            return None
        depth = reading.depth_m
        # A surfaced sensor reads slightly negative; nonsense beyond that is a fault.
        if not math.isfinite(depth) or depth < -1.0 or depth > cfg.max_depth_m:
            return None
        error = self.mission.depth_ref_m - depth
        self.error = error
        u = self._update(self._controller, error, reading.stamp, cfg.nominal_dt_s)
        return BehaviourCommand(reading.stamp, self.name, {Dof.HEAVE: u})
