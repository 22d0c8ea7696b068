"""rovapp-low-battery: surface when the battery runs low (the plugin guide's worked example)."""

from rovapp_low_battery.behaviour import LowBatteryConfig, LowBatterySurface

__all__ = ["LowBatteryConfig", "LowBatterySurface"]
