"""The optional low-pass filter of the sonar ranges (the paper filters its 5-range records)."""

from __future__ import annotations

import math

from pydantic import Field

from rovapp.models import StrictModel

__all__ = ["LowPass", "LowPassConfig"]


class LowPassConfig(StrictModel):
    """First-order low-pass filter per sonar angle."""

    enabled: bool = Field(False, description="filter the published ranges")
    time_constant_s: float = Field(0.5, gt=0.0, le=60.0, description="filter time constant, s")
    reset_after_s: float = Field(
        2.0, gt=0.0, le=600.0, description="restart from the raw value after a gap this long, s"
    )


class LowPass:
    """Exponential smoothing ``y += (1 − e^(−Δt/τ))·(x − y)`` on irregular samples.

    A missing value (``nan``) passes through as ``nan`` and leaves the state alone, so one lost
    echo neither poisons the filter nor is replaced by an old value.
    """

    def __init__(self, config: LowPassConfig) -> None:
        self._config = config
        self._y = math.nan
        self._t: float | None = None

    def update(self, x: float, t: float) -> float:
        """Filter the sample ``x`` measured at ``t``."""
        if not math.isfinite(x):
            return math.nan
        last = self._t
        if last is None or not math.isfinite(self._y) or t - last > self._config.reset_after_s:
            self._y = x
        else:
            alpha = 1.0 - math.exp(-max(0.0, t - last) / self._config.time_constant_s)
            self._y += alpha * (x - self._y)
        self._t = t
        return self._y
