"""Ping1D echosounder: distance of the strongest early return inside a 30° cone.

The cone is sampled by a centre ray and two rings of six; the reported distance is the nearest
ray whose echo is within 6 dB of the strongest one (the device tracks the first strong
return), plus Gaussian noise proportional to range and a 1 mm quantisation. Confidence follows
the signal-to-noise ratio; readings outside 0.5–30 m, or randomly dropped, are invalid.
"""

from __future__ import annotations

import math

import numpy as np

from rovapp.sim.config import Ping1DConfig
from rovapp.sim.sensor_models.beams import beam_directions, sensor_origin
from rovapp.sim.state import Ping1DReading
from rovapp.sim.world import World

__all__ = ["Ping1DModel"]

_ABSORPTION_DB_PER_M = 0.05  # two-way at 115 kHz
_SOURCE_DB = 60.0  # echo level of a normal wall at 1 m, above the noise floor


class Ping1DModel:
    """Seeded Ping1D model.

    Args:
        cfg: mount, beam and noise configuration.
        rng: the model's own random generator.
    """

    def __init__(self, cfg: Ping1DConfig, rng: np.random.Generator) -> None:
        self.cfg = cfg
        self.rng = rng
        half = math.radians(cfg.beam_width_deg / 2.0)
        offs_b = [0.0]
        offs_e = [0.0]
        for frac in (0.4, 0.8):
            for k in range(6):
                a = k * math.pi / 3.0
                offs_b.append(frac * half * math.cos(a))
                offs_e.append(frac * half * math.sin(a))
        # Body-frame rays, fixed: each reading only rotates them into the tank frame.
        self._fan = beam_directions(
            np.array(offs_b) + math.radians(cfg.yaw_deg),
            np.array(offs_e) + math.radians(cfg.pitch_deg),
            (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0),
        )
        # One-way -3 dB at the cone edge, two-way pattern.
        frac2 = (np.array(offs_b) ** 2 + np.array(offs_e) ** 2) / (half * half)
        self._w = np.exp(-2.0 * math.log(2.0) * frac2)

    def measure(
        self, world: World, position: tuple[float, float, float], rot: tuple[float, ...]
    ) -> Ping1DReading:
        """One reading from the vehicle pose."""
        cfg = self.cfg
        origin = sensor_origin(position, rot, cfg.position_m)
        hits = world.cast(origin, self._fan @ np.asarray(rot).reshape(3, 3).T)
        r = hits.distance
        if hits.all_finite:
            # Every ray hit (always, from inside the tank): the masks below would select every
            # element, so they are skipped; the same values, four numpy calls fewer at 10 Hz.
            drop = self.rng.random() < cfg.dropout_probability
            if drop:
                return Ping1DReading(0.0, 0, False)
            rr = np.maximum(r, 0.05)
            absorbed = rr
        else:
            finite = np.isfinite(r)
            drop = self.rng.random() < cfg.dropout_probability
            if not finite.any() or drop:
                return Ping1DReading(0.0, 0, False)
            rr = np.where(finite, np.maximum(r, 0.05), np.inf)
            absorbed = np.where(finite, rr, 0.0)
        level_db = (
            10.0 * np.log10(self._w * np.maximum(hits.cos_incidence, 1e-6) / (rr * rr) + 1e-30)
            - _ABSORPTION_DB_PER_M * absorbed
        )
        best = float(level_db.max())
        strong = level_db >= best - 6.0
        true_r = float(rr[strong].min())
        if not cfg.min_range_m <= true_r <= cfg.max_range_m:
            return Ping1DReading(0.0, 0, False)
        measured = true_r + self.rng.normal(0.0, cfg.noise_fraction * true_r)
        measured = round(max(measured, 0.0), 3)
        snr = _SOURCE_DB + best
        conf = int(min(max((snr - 6.0) / 30.0 * 100.0 + self.rng.normal(0.0, 2.0), 0.0), 100.0))
        return Ping1DReading(measured, conf, True)
