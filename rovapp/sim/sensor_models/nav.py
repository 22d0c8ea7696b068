"""Compass and Bar30 models."""

from __future__ import annotations

import math

import numpy as np

from rovapp.sim.config import Bar30Config, CompassConfig
from rovapp.sim.sensor_models.beams import sensor_origin
from rovapp.sim.state import Bar30Reading

__all__ = ["Bar30Model", "CompassModel"]

_BLOCK = 256


class _Normals:
    """Standard normal draws of one generator, fetched a block at a time.

    The values and their order are those of one ``rng.normal(0.0, s)`` call per draw (numpy
    computes that as ``0.0 + s * z`` from the same standard normal sequence an array draw
    gives), so readings are unchanged; a scalar Generator call costs ~1.5 µs, and the
    autopilot reads the compass at 50 Hz and the Bar30 at 20 Hz. Only the generator's
    position runs ahead, and each model owns its generator.
    """

    __slots__ = ("_buf", "_i", "_rng")

    def __init__(self, rng: np.random.Generator) -> None:
        self._rng = rng
        self._buf: list[float] = []
        self._i = 0

    def normal(self, scale: float) -> float:
        """One draw of N(0, scale²), as ``rng.normal(0.0, scale)`` gives it."""
        i = self._i
        if i == len(self._buf):
            self._buf = self._rng.standard_normal(_BLOCK).tolist()
            i = 0
        self._i = i + 1
        return 0.0 + scale * self._buf[i]


class CompassModel:
    """Magnetic heading = true yaw + declination + constant bias + white noise.

    Args:
        cfg: noise, bias and declination.
        rng: the model's own random generator.
    """

    def __init__(self, cfg: CompassConfig, rng: np.random.Generator) -> None:
        self.cfg = cfg
        self.rng = rng
        self._normals = _Normals(rng)

    def measure(self, yaw_rad: float) -> float:
        """Heading in degrees, [0, 360)."""
        cfg = self.cfg
        h = math.degrees(yaw_rad) + cfg.declination_deg + cfg.bias_deg
        if cfg.noise_rms_deg > 0.0:
            h += self._normals.normal(cfg.noise_rms_deg)
        h %= 360.0
        return 0.0 if h >= 360.0 else h  # -1e-17 % 360 rounds to 360.0


class Bar30Model:
    """Absolute pressure from the depth of the sensor port, quantised, with noise.

    Args:
        cfg: mount, resolution and noise.
        atmospheric_pa: surface air pressure.
        density: water density, kg/m³.
        gravity: m/s².
        temperature_c: water temperature.
        rng: the model's own random generator.
    """

    def __init__(
        self,
        cfg: Bar30Config,
        atmospheric_pa: float,
        density: float,
        gravity: float,
        temperature_c: float,
        rng: np.random.Generator,
    ) -> None:
        self.cfg = cfg
        self.p0 = atmospheric_pa
        self.rho_g = density * gravity
        self.temperature_c = temperature_c
        self.rng = rng
        self._normals = _Normals(rng)

    def measure(self, position: tuple[float, float, float], rot: tuple[float, ...]) -> Bar30Reading:
        """One reading for the body pose."""
        cfg = self.cfg
        z = sensor_origin(position, rot, cfg.position_m)[2]
        p = self.p0 + self.rho_g * max(z, 0.0)
        if cfg.noise_std_pa > 0.0:
            p += self._normals.normal(cfg.noise_std_pa)
        if cfg.resolution_pa > 0.0:
            p = round(p / cfg.resolution_pa) * cfg.resolution_pa
        t = self.temperature_c
        if cfg.temperature_noise_c > 0.0:
            t += self._normals.normal(cfg.temperature_noise_c)
        return Bar30Reading(pressure_pa=p, temperature_c=round(t, 2))
