"""Pressure → depth, the physical limits of a Bar30, and the shared depth config."""

from __future__ import annotations

import math

from pydantic import Field

from rovapp.models import StrictModel

__all__ = ["DepthConfig", "G", "check_depth_reading", "depth_from_pressure"]

#: Standard gravity, m/s².
G = 9.80665


class DepthConfig(StrictModel):
    """Fluid, surface pressure and the accepted ranges."""

    fluid_density_kg_m3: float = Field(
        1028.0, ge=900.0, le=1100.0, description="997 fresh, 1029 sea; paper's tank ≈1028"
    )
    surface_pressure_pa: float = Field(
        101325.0, ge=50_000.0, le=120_000.0, description="absolute pressure at depth 0, Pa"
    )
    calibrate_on_start: bool = Field(
        False, description="take surface_pressure from the first readings (vehicle at surface!)"
    )
    calibration_samples: int = Field(
        10, ge=1, le=1000, description="readings averaged by a surface calibration"
    )
    min_depth_m: float = Field(-1.0, ge=-10.0, le=0.0, description="shallower is rejected, m")
    max_depth_m: float = Field(300.0, gt=0.0, le=1000.0, description="deeper is rejected, m")


def depth_from_pressure(pressure_pa: float, config: DepthConfig, surface_pa: float) -> float:
    """Depth (m, positive down) of an absolute pressure."""
    return (pressure_pa - surface_pa) / (config.fluid_density_kg_m3 * G)


def check_depth_reading(
    pressure_pa: float, temperature_c: float, depth_m: float, config: DepthConfig
) -> str | None:
    """Why a reading is physically impossible for a Bar30 (0-30 bar, −20..85 °C), or ``None``."""
    if not all(math.isfinite(v) for v in (pressure_pa, temperature_c, depth_m)):
        return "non-finite value"
    if not 0.0 < pressure_pa <= 3.1e6:
        return f"pressure {pressure_pa:.0f} Pa outside 0..30 bar"
    if not -20.0 <= temperature_c <= 85.0:
        return f"temperature {temperature_c:.2f} °C outside -20..85"
    if not config.min_depth_m <= depth_m <= config.max_depth_m:
        return f"depth {depth_m:.3f} m outside {config.min_depth_m}..{config.max_depth_m} m"
    return None
