"""Cruise behaviour: the mission's surge command (forward speed along the wall).

Surge is open loop (there is no speed sensor), so the one thing this behaviour checks is that
the vehicle can still see: it starves — and the fused surge drops to zero — when the compass,
or both wall-distance sensors (Ping1D and sonar), are stale. Moving on blind is never right.
"""

from __future__ import annotations

from pydantic import Field

from rovapp.behaviours.base import BehaviourBase
from rovapp.messages import BehaviourCommand, Dof, Topics
from rovapp.models import StrictModel
from rovapp.plugins import PluginContext

__all__ = ["CruiseBehaviour", "CruiseConfig"]


class CruiseConfig(StrictModel):
    """``[behaviours.cruise]``."""

    max_surge: float = Field(1.0, gt=0, le=1, description="clamp of the mission's surge command")
    heading_max_age_s: float = Field(0.5, gt=0, le=10, description="compass staleness limit")
    range_max_age_s: float = Field(
        0.5, gt=0, le=10, description="staleness limit of the Ping1D and of the sonar"
    )


class CruiseBehaviour(BehaviourBase):
    """Surge behaviour: open loop, the speed comes from the mission phase."""

    Config = CruiseConfig
    dofs = frozenset({Dof.SURGE})

    def __init__(self, config: CruiseConfig, ctx: PluginContext) -> None:
        super().__init__(config, ctx)

    def compute(self, now: float) -> BehaviourCommand | None:
        """Surge at the mission's speed, braking near the wall ahead."""
        cfg: CruiseConfig = self.config
        bus = self.bus
        blind = bus.is_stale(Topics.PING1D, cfg.range_max_age_s) and bus.is_stale(
            Topics.SONAR, cfg.range_max_age_s
        )
        if bus.is_stale(Topics.HEADING, cfg.heading_max_age_s) or blind:
            return None
        limit = cfg.max_surge
        surge = min(limit, max(-limit, self.mission.surge_command))
        self.error = None
        return BehaviourCommand(now, self.name, {Dof.SURGE: surge})
