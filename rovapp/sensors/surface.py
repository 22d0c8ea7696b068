"""Surface calibration: the absolute pressure that counts as depth 0."""

from __future__ import annotations

import asyncio

from rovapp.sensors.depth import DepthConfig

__all__ = ["SurfaceCalibration"]


class SurfaceCalibration:
    """Holds the surface pressure; can re-measure it from the next readings.

    Starts from ``config.surface_pressure_pa``; with ``calibrate_on_start`` (or after
    :meth:`start`) the next ``calibration_samples`` pressures are averaged into it. The vehicle
    must be at the surface meanwhile: this is what ArduSub's "calibrate pressure" does.
    """

    def __init__(self, config: DepthConfig) -> None:
        self._n = config.calibration_samples
        self.pressure_pa = config.surface_pressure_pa
        self._samples: list[float] | None = [] if config.calibrate_on_start else None
        self._done: asyncio.Future[float] | None = None

    @property
    def calibrating(self) -> bool:
        """Whether readings are being collected."""
        return self._samples is not None

    def start(self) -> asyncio.Future[float]:
        """Collect the next readings; the future resolves to the new surface pressure (Pa)."""
        self._samples = []
        self._done = asyncio.get_running_loop().create_future()
        return self._done

    def offer(self, pressure_pa: float) -> None:
        """Feed a raw pressure (Pa); completes a running calibration."""
        if self._samples is None or not 50_000.0 <= pressure_pa <= 120_000.0:
            return  # not calibrating, or clearly not at the surface
        self._samples.append(pressure_pa)
        if len(self._samples) >= self._n:
            self.pressure_pa = sum(self._samples) / len(self._samples)
            self._samples = None
            if self._done is not None and not self._done.done():
                self._done.set_result(self.pressure_pa)
