"""Heading behaviour: hold β_ref = β_cp + θ_m (parallel to the wall), or the mission's heading.

θ_m comes from a line fit through the sector returns (:func:`~rovapp.behaviours.geometry.
fit_wall`); β_ref is fixed at each new scan and held until the next one. When the mission sets
an explicit heading (corner turns, the initial scan), that is β_ref instead. The yaw command
is the controller's output for e = β_ref − β_cp in degrees (positive = turn clockwise),
computed at the control rate against the compass.
"""

from __future__ import annotations

from pydantic import Field

from rovapp.behaviours.base import BehaviourBase
from rovapp.behaviours.geometry import fit_wall
from rovapp.behaviours.references import wrap_deg
from rovapp.fuzzy.controllers import ControllerConfig, IT2FuzzyPDConfig, build_controller
from rovapp.messages import BehaviourCommand, Dof, Topics
from rovapp.models import StrictModel
from rovapp.plugins import PluginContext

__all__ = ["HeadingBehaviour", "HeadingConfig"]


class HeadingConfig(StrictModel):
    """``[behaviours.heading]``."""

    controller: ControllerConfig = Field(
        default_factory=lambda: IT2FuzzyPDConfig(ge=1 / 90, gde=0.3, gu=0.1),
        description="yaw controller; error in degrees",
    )
    heading_max_age_s: float = Field(0.5, gt=0, le=10, description="compass staleness limit")
    sonar_max_age_s: float = Field(2.0, gt=0, le=30, description="sonar scan staleness limit")
    min_beams: int = Field(3, ge=2, le=16, description="fewest returns for the wall fit")
    max_fit_rms_m: float = Field(0.03, gt=0, le=1, description="largest wall-fit residual")
    hold_at_corner: bool = Field(
        True, description="keep β_ref while the contour says corner (the fit sees two walls)"
    )
    max_reference_step_deg: float = Field(
        15.0, gt=0, le=180, description="a new β_ref further than this from the last is rejected"
    )
    nominal_dt_s: float = Field(0.05, gt=0, le=2, description="dt of the first step")


class HeadingBehaviour(BehaviourBase):
    """Yaw behaviour of the HNS."""

    Config = HeadingConfig
    dofs = frozenset({Dof.YAW})

    def __init__(self, config: HeadingConfig, ctx: PluginContext) -> None:
        super().__init__(config, ctx)
        self._controller = build_controller(config.controller)
        self._controllers = [self._controller]
        self._heading = self.latest(Topics.HEADING)
        self._sonar = self.latest(Topics.SONAR)
        #: β_ref of the last step (degrees), for the mission and the debug record.
        self.reference_deg: float | None = None
        self._scan_stamp: float | None = None
        self._wall_ref: float | None = None
        self._wall_ref_stamp: float | None = None

    def reset(self) -> None:
        """Forget the heading reference too."""
        super().reset()
        self.reference_deg = None
        self._scan_stamp = None
        self._wall_ref = None
        self._wall_ref_stamp = None

    def _wall_reference(self, now: float, heading_deg: float) -> tuple[float, float] | None:
        """β_ref from the latest scan: β_cp at the scan's arrival plus that scan's θ_m.

        The reference is held between scans and the error is taken against the compass at
        the control rate, so the sonar's low scan rate limits how often the *reference*
        moves, not how fast the heading loop reacts.
        """
        cfg: HeadingConfig = self.config
        scan = self.fresh(Topics.SONAR, self._sonar, now, cfg.sonar_max_age_s)
        if scan is None:
            return None
        if scan.stamp != self._scan_stamp:
            self._scan_stamp = scan.stamp
            fit = fit_wall(
                scan.angles_deg,
                scan.ranges_m,
                self.mission.wall_side,
                min_points=cfg.min_beams,
                max_rms_m=cfg.max_fit_rms_m,
            )
            # A scan that fits no wall, one seen at a corner (two walls in view) and an
            # implausible jump all keep the previous reference, which then ages. Without a
            # reference any fit is taken: a wall seen at an angle also looks like a corner.
            if fit is not None and (self._wall_ref is None or not self._at_corner()):
                new_ref = (heading_deg + fit.theta_deg) % 360.0
                old = self._wall_ref
                if old is None or abs(wrap_deg(new_ref - old)) <= cfg.max_reference_step_deg:
                    self._wall_ref = new_ref
                    self._wall_ref_stamp = scan.stamp
        ref, ref_stamp = self._wall_ref, self._wall_ref_stamp
        if ref is None or ref_stamp is None or now - ref_stamp > cfg.sonar_max_age_s:
            return None  # never steer by a reference older than the sonar staleness limit
        return ref, ref_stamp

    def _at_corner(self) -> bool:
        if not self.config.hold_at_corner:
            return False
        contour = self.bus.last(Topics.CONTOUR)
        fresh = not self.bus.is_stale(Topics.CONTOUR, self.config.sonar_max_age_s)
        return contour is not None and fresh and contour.corner_probability > 0.5

    def compute(self, now: float) -> BehaviourCommand | None:
        """Yaw toward the heading reference from a fresh compass reading."""
        cfg: HeadingConfig = self.config
        heading = self.fresh(Topics.HEADING, self._heading, now, cfg.heading_max_age_s)
        if heading is None:
            return None
        target = self.mission.heading_target_deg
        stamp = heading.stamp
        if target is None:
            wall = self._wall_reference(now, heading.heading_deg)
            if wall is None:
                return None
            target, scan_stamp = wall
            stamp = min(stamp, scan_stamp)
        else:
            self._scan_stamp = None  # re-fit on the next scan when wall mode resumes
            self._wall_ref = None
            self._wall_ref_stamp = None
        error = wrap_deg(target - heading.heading_deg)
        self.reference_deg = target % 360.0
        self.error = error
        u = self._update(self._controller, error, heading.stamp, cfg.nominal_dt_s)
        return BehaviourCommand(stamp, self.name, {Dof.YAW: u})
