"""Low-battery surface: when the pack runs low, stop the mission's dive and come up.

The autopilot measures the battery (a power sense module) and reports it in SYS_STATUS
(``voltage_battery``, mV). Under thrust the voltage sags and recovers when the thrusters rest,
so one low reading means nothing: the voltage must stay below ``low_v`` for ``hold_s`` before
the behaviour acts. Then it latches (a battery does not come back): it commands heave up
(``ascend_heave``) with no surge and no sway, straight up, to ``surface_depth_m`` below the
surface, and holds there (heave 0: ArduSub's ALT_HOLD keeps the depth) for the crew to recover
it; the sonars stay under water and keep the wall failsafe informed. Without a fresh depth it
keeps ascending: the surface is the safe side. ``error`` is the arbiter's input:
1.0 once latched, 0.0 while the battery is fine, ``None`` while the voltage is unknown.
"""

from __future__ import annotations

from pydantic import Field

from rovapp.sdk import Behaviour, BehaviourCommand, Dof, PluginContext, StrictModel, Topics


class LowBatteryConfig(StrictModel):
    """``[behaviours.<name>]`` with ``plugin = "low_battery_surface"``."""

    low_v: float = Field(14.0, gt=0, le=60, description="pack voltage that counts as low, V")
    hold_s: float = Field(5.0, ge=0, le=600, description="low for this long before acting, s")
    max_age_s: float = Field(5.0, gt=0, le=60, description="SYS_STATUS older than this: unknown")
    ascend_heave: float = Field(0.6, gt=0, le=1, description="heave command while surfacing (up)")
    surface_depth_m: float = Field(
        0.3, ge=0, le=10, description="stop ascending at this depth, m (0: break the surface)"
    )
    depth_max_age_s: float = Field(0.5, gt=0, le=10, description="depth older than this: unknown")


class LowBatterySurface(Behaviour[LowBatteryConfig]):
    """The ``low_battery_surface`` behaviour (heave, surge and sway)."""

    Config = LowBatteryConfig
    dofs = frozenset({Dof.HEAVE, Dof.SURGE, Dof.SWAY})
    telemetry_read = ("SYS_STATUS",)

    def __init__(self, config: LowBatteryConfig, ctx: PluginContext) -> None:
        super().__init__(config, ctx)
        self.battery = self.telemetry("SYS_STATUS")
        self.depth = self.latest(Topics.DEPTH)
        self.low_since: float | None = None
        self.surfacing = False

    def reset(self) -> None:
        """Forget a low reading in progress; a latched surfacing stays latched."""
        super().reset()
        self.low_since = None
        if self.surfacing:
            self.error = 1.0

    def compute(self, now: float) -> BehaviourCommand | None:
        """Heave up once the voltage has been low for ``hold_s``; else an empty command."""
        cfg = self.config
        volts = self.battery.value("voltage_battery", now, cfg.max_age_s)
        if volts is None and not self.surfacing:
            return None  # unknown: never act on an old reading
        if volts is not None and not self.surfacing:
            if volts >= cfg.low_v:
                self.low_since = None
            elif self.low_since is None:
                self.low_since = now
            if self.low_since is not None and now - self.low_since >= cfg.hold_s:
                self.surfacing = True
                self.log.warning("low battery: surfacing", volts=round(volts, 2), low_v=cfg.low_v)
        if not self.surfacing:
            self.error = 0.0
            return self.command(now, {})
        self.error = 1.0
        depth = self.fresh(Topics.DEPTH, self.depth, now, cfg.depth_max_age_s)
        up = depth is None or depth.depth_m > cfg.surface_depth_m
        heave = -cfg.ascend_heave if up else 0.0  # heave is positive down
        return self.command(now, {Dof.HEAVE: heave, Dof.SURGE: 0.0, Dof.SWAY: 0.0})
