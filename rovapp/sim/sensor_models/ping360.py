"""Ping360-like scanning sonar: one echo-intensity profile per commanded head angle.

The model is deliberately physical rather than a range with noise, so a driver has to detect
the return exactly as it would on the real device:

* the beam (3° × 25° by default, narrower at higher frequency) is sampled by a fan of rays with
  a two-way Gaussian beam pattern; every ray hitting a surface deposits an echo at its range
  (split between the two neighbouring samples, so the echo moves smoothly) with level
  ∝ reflectivity · cos(incidence) / r² · 10^(−α r / 10) (Lambertian area scattering);
* the deposit is smeared by the transmit pulse (duration chosen as the device's host software
  does, from the sample period and range);
* a second, weaker echo at twice the range models the wall → hull → wall multipath, and a
  few random point echoes per ping model clutter in the water column (bubbles, particles);
* fully developed speckle multiplies the echo intensity by an exponential variate per sample,
  electronic noise adds an exponential floor, the transmit leaks into the first centimetres;
* the receiver gain (0 low, 1 normal, 2 high) shifts the log-compressed output, which is
  quantised to uint8 and saturates at 255 like the device's ``device_data``.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from rovapp.sim.config import Ping360Config
from rovapp.sim.sensor_models.beams import beam_directions, sensor_origin
from rovapp.sim.world import SURFACE, World

__all__ = [
    "Ping360Model",
    "ping360_range_m",
    "ping360_reply_time_s",
    "ping360_transmit_duration_us",
]

_TICK_S = 25e-9
_LN2 = math.log(2.0)
_DB = math.log(10.0) / 10.0  # 10^(x/10) = exp(_DB * x)
#: Pulse length (samples), pulse kernel, ring-down intensity, noise scale.
_Settings = tuple[int, NDArray[np.float64], NDArray[np.float64], float]


def ping360_range_m(
    sample_period_ticks: int, number_of_samples: int, speed_of_sound: float
) -> float:
    """Range covered by a profile: N · sample_period · 25 ns · c / 2."""
    return number_of_samples * sample_period_ticks * _TICK_S * speed_of_sound / 2.0


def ping360_transmit_duration_us(
    sample_period_ticks: int, number_of_samples: int, speed_of_sound: float
) -> float:
    """Transmit duration the host software picks (ping-viewer's ``adjustTransmitDuration``)."""
    period_us = sample_period_ticks * _TICK_S * 1e6
    rng = ping360_range_m(sample_period_ticks, number_of_samples, speed_of_sound)
    tx = max(2.5 * period_us, 8000.0 * rng / speed_of_sound)
    return min(max(tx, 5.0), 500.0, 64.0 * period_us)


def ping360_reply_time_s(
    sample_period_ticks: int,
    number_of_samples: int,
    *,
    step_grad: int = 1,
    baud: int | None = 115200,
) -> float:
    """Approximate time from ``transducer`` to ``device_data`` on the real device.

    Motor step (≈1.5 ms per gradian), transmit and listening time, and the serial transfer of
    the profile (10 bits per byte at ``baud``; ``None`` for a USB/Ethernet link).
    """
    listen = sample_period_ticks * _TICK_S * number_of_samples
    motor = 0.0015 * max(step_grad, 1)
    link = 0.0 if baud is None else (number_of_samples + 22) * 10.0 / baud
    return motor + listen + 0.0005 + link


class Ping360Model:
    """Echo profiles of a Ping360-like sonar.

    Args:
        cfg: sonar configuration (mount, beam, levels).
        sound_speed_m_s: true speed of sound in the tank.
        reflectivity: backscatter strength of walls, floor and obstacles.
        rng: the model's own random generator.
    """

    def __init__(
        self,
        cfg: Ping360Config,
        sound_speed_m_s: float,
        reflectivity: float,
        rng: np.random.Generator,
    ) -> None:
        self.cfg = cfg
        self.c = sound_speed_m_s
        self.reflectivity = reflectivity
        self.rng = rng
        nh, nv = cfg.rays_h, cfg.rays_v
        # Stratified fan across ±0.8 of the -3 dB width (beyond it the two-way pattern is
        # below -15 dB), in units of the beam width, each ray jittered once inside its cell so
        # the rays do not form a regular comb; every ping then shifts the whole fan by a random
        # fraction of a cell, so over pings the rays cover the surface continuously.
        fh = np.linspace(-0.8, 0.8, nh) if nh > 1 else np.zeros(1)
        fv = np.linspace(-0.8, 0.8, nv) if nv > 1 else np.zeros(1)
        gh, gv = np.meshgrid(fh, fv, indexing="ij")
        self._cell_h = 1.6 / (nh - 1) if nh > 1 else 0.0
        self._cell_v = 1.6 / (nv - 1) if nv > 1 else 0.0
        jit = rng.random((2, gh.size)) - 0.5
        self._fh = gh.ravel() + jit[0] * self._cell_h
        self._fv = gv.ravel() + jit[1] * self._cell_v
        self._k = self._fh.shape[0]
        self._fans: dict[float, tuple[NDArray[np.float64], NDArray[np.float64]]] = {}
        self._source = 10.0 ** (cfg.source_level_db / 10.0)
        self._mp_gain = 10.0 ** (cfg.multipath_db / 10.0) * 0.25  # 1/(2r)² vs 1/r²
        self._cache: dict[tuple[int, int, float], _Settings] = {}
        self._refl_table = np.zeros(0)  # see _reflectivity_of

    def head_bearing_rad(self, angle_grad: float) -> float:
        """Bearing from the bow (clockwise +) of the beam at head angle ``angle_grad``."""
        s = 1.0 if self.cfg.head_clockwise else -1.0
        return math.radians(self.cfg.head_zero_yaw_deg + s * 0.9 * angle_grad)

    def head_angle_for_bearing(self, bearing_deg: float) -> int:
        """Head angle (gradians 0..399) whose beam points at body bearing ``bearing_deg``."""
        s = 1.0 if self.cfg.head_clockwise else -1.0
        return round(s * (bearing_deg - self.cfg.head_zero_yaw_deg) / 0.9) % 400

    def bearing_for_sector_angle(self, sector_deg: float) -> float:
        """Body bearing (deg, clockwise from the bow) of one of the paper's sector angles.

        The paper's sonar frame has 180° perpendicular to the followed wall and 90° at the bow,
        so on the port side bearing = 90° − α and on the starboard side bearing = α − 90°.
        """
        if self.cfg.sector_side == "port":
            return 90.0 - sector_deg
        return sector_deg - 90.0

    def centre_ray(
        self,
        world: World,
        position: tuple[float, float, float],
        rot: tuple[float, ...],
        bearing_deg: float,
    ) -> tuple[float, int]:
        """Distance and surface id of the beam's centre ray at body ``bearing_deg``."""
        origin = sensor_origin(position, rot, self.cfg.position_m)
        b = math.radians(bearing_deg)
        cb, sb = math.cos(b), math.sin(b)
        direction = (
            rot[0] * cb + rot[1] * sb,
            rot[3] * cb + rot[4] * sb,
            rot[6] * cb + rot[7] * sb,
        )
        return world.cast_one(origin, direction)

    def profile(
        self,
        world: World,
        position: tuple[float, float, float],
        rot: tuple[float, ...],
        angle_grad: int,
        sample_period_ticks: int,
        number_of_samples: int,
        gain_setting: int,
        transmit_frequency_khz: float,
        speed_of_sound: float,
    ) -> NDArray[np.uint8]:
        """One ``device_data`` profile (uint8, first sample nearest the transducer)."""
        counts = self.counts(
            world,
            position,
            rot,
            angle_grad,
            sample_period_ticks,
            number_of_samples,
            gain_setting,
            transmit_frequency_khz,
            speed_of_sound,
        )
        # Clip to 0..255 (np.clip's wrapper costs more than the two ufuncs), then quantise.
        np.maximum(counts, 0.0, out=counts)
        np.minimum(counts, 255.0, out=counts)
        out: NDArray[np.uint8] = counts.astype(np.uint8)
        return out

    def counts(
        self,
        world: World,
        position: tuple[float, float, float],
        rot: tuple[float, ...],
        angle_grad: int,
        sample_period_ticks: int,
        number_of_samples: int,
        gain_setting: int,
        transmit_frequency_khz: float,
        speed_of_sound: float,
    ) -> NDArray[np.float64]:
        """The profile before quantisation: log-compressed intensity in counts, unclipped.

        Takes the same arguments as :meth:`profile` and draws the same random numbers (one
        ping's worth); :meth:`profile` is this clipped to 0..255 and truncated to uint8.
        """
        # Every ping runs this (25 a second in the demo) on arrays of ~85 rays and ~1200 samples,
        # where numpy's per-call cost dominates: the arithmetic below is written with as few
        # calls and temporaries as possible, in place where an array is ours, but every value is
        # computed by the same operations in the same order, so results are bit-identical to
        # the plain form (tests/sim/test_fast_paths.py keeps that form and compares bytes).
        cfg = self.cfg
        n = number_of_samples
        origin = sensor_origin(position, rot, cfg.position_m)
        fan, w = self._fan(transmit_frequency_khz)
        rng = self.rng
        s_h, s_v = rng.random(2).tolist()
        scale = 750.0 / transmit_frequency_khz
        b = self.head_bearing_rad(angle_grad) + math.radians(
            (s_h - 0.5) * self._cell_h * cfg.beam_width_h_deg * scale
        )
        e = math.radians((s_v - 0.5) * self._cell_v * cfg.beam_width_v_deg * scale)
        hits = world.cast(origin, fan @ _fan_rotation(rot, b, e).T)
        period_s = sample_period_ticks * _TICK_S
        dr = self.c * period_s / 2.0  # true metres per sample
        alpha = cfg.absorption_db_per_m * (transmit_frequency_khz / 750.0) ** 1.5
        r = hits.distance
        k = r.shape[0]
        finite = hits.all_finite
        if not finite:
            fin = np.isfinite(r)
            r = np.where(fin, r, 0.0)
        # Lambertian level w · refl · cos i / r² · 10^(−α r / 10); the water surface scatters
        # little (0.05), every other surface with the tank's reflectivity.
        refl = self._reflectivity_of(hits.surface)
        rr = np.maximum(r, 0.05)
        cos_i = hits.cos_incidence
        atten = np.exp((-alpha * _DB) * rr)
        level = w * refl
        level *= cos_i
        rr *= rr
        level /= rr
        level *= atten
        if not finite:
            level = np.where(fin, level, 0.0)
        # Wall → hull → wall: needs near-normal incidence for the hull to send it back.
        c2 = cos_i * cos_i
        mp = self._mp_gain * c2
        mp *= c2
        mp *= level
        mp *= atten
        # Deposit positions (fractional samples) and weights: direct echoes, multipath at twice
        # the range, then clutter, in this order (the order the bins accumulate in).
        clutter = 0
        if cfg.clutter_per_m > 0.0:
            # Spurious point scatterers in the water column, uniformly in range.
            clutter = int(rng.poisson(cfg.clutter_per_m * n * dr))
        pos = np.empty(2 * k + clutter)
        wts = np.empty(2 * k + clutter)
        np.divide(r, dr, out=pos[:k])
        np.multiply(r, 2.0, out=pos[k : 2 * k])
        pos[k : 2 * k] /= dr
        wts[:k] = level
        wts[k : 2 * k] = mp
        if clutter:
            np.multiply(rng.random(clutter), n - 1, out=pos[2 * k :])
            db = cfg.clutter_level_db + 8.0 * rng.standard_normal(clutter)
            np.exp(_DB * db, out=wts[2 * k :])
        signal = _deposit(pos, wts, n)
        pulse, kernel, ring, floor = self._cached(sample_period_ticks, n, dr, speed_of_sound)
        draws = rng.standard_exponential(2 * (n + 1))
        noise = draws[n + 1 :]
        if cfg.speckle:
            # Speckle per scatterer cell, then the pulse smears it: neighbouring samples of
            # one echo are correlated over the pulse length, as on the device.
            signal *= draws[: n + 1]
        if pulse > 1:
            signal = np.convolve(signal, kernel)
            # The receiver bandwidth (~1/pulse) correlates the noise over the same length.
            noise = np.convolve(noise, kernel)
        # total = signal · source + ring + floor · noise, then log-compressed to counts.
        total = signal[:n]
        total *= self._source
        total += ring
        noise = noise[:n]
        noise *= floor
        total += noise
        np.log10(total, out=total)
        total *= 10.0 / cfg.db_per_count
        total += (
            (gain_setting - 1) * cfg.gain_step_db - cfg.noise_floor_db + 10.0
        ) / cfg.db_per_count
        return total

    def _fan(self, freq_khz: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Body-frame unit rays of the beam at bearing 0 and their normalised weights."""
        hit = self._fans.get(freq_khz)
        if hit is None:
            cfg = self.cfg
            scale = 750.0 / freq_khz  # beam width ∝ wavelength
            bear = np.radians(self._fh * cfg.beam_width_h_deg * scale)
            elev = np.radians(self._fv * cfg.beam_width_v_deg * scale)
            fan = beam_directions(bear, elev, (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0))
            # Two-way Gaussian pattern, -3 dB one way at half the beam width.
            w = np.exp(-8.0 * _LN2 * (self._fh**2 + self._fv**2))
            hit = (fan, w / w.sum())
            self._fans[freq_khz] = hit
        return hit

    def _reflectivity_of(self, surface: NDArray[np.int64]) -> NDArray[np.float64]:
        """Backscatter strength per hit surface id: 0.05 for the water surface, else the walls'.

        A table lookup (one ``take``) rather than a compare and a select per ping; the table
        grows to the largest id seen (obstacles are numbered from 7 in config order).
        """
        table = self._refl_table
        top = int(surface.max()) if surface.shape[0] else 0
        if top >= table.shape[0] or table[0] != self.reflectivity:  # grown, or changed since
            table = np.full(max(top + 1, SURFACE + 1), self.reflectivity)
            table[SURFACE] = 0.05
            self._refl_table = table
        out: NDArray[np.float64] = table.take(surface)
        return out

    def _cached(self, ticks: int, n: int, dr: float, speed_of_sound: float) -> _Settings:
        """Pulse length, kernel, ring-down and noise scale for one set of profile settings."""
        key = (ticks, n, speed_of_sound)
        hit = self._cache.get(key)
        if hit is None:
            cfg = self.cfg
            tx_us = ping360_transmit_duration_us(ticks, n, speed_of_sound)
            pulse = max(1, round(tx_us * 1e-6 / (ticks * _TICK_S)))
            kernel = np.ones(pulse)
            ranges = (np.arange(n) + 0.5) * dr
            ring = np.zeros(n)
            if cfg.blanking_m > 0.0:
                # Transducer ring-down right after the transmit, gone by the blanking range.
                ring = self._source * np.exp(-ranges * (15.0 / cfg.blanking_m))
            # Echoes add up over the pulse (kernel) but the noise is averaged (kernel / pulse).
            hit = (pulse, kernel, ring, 10.0 ** (cfg.noise_floor_db / 10.0) / pulse)
            self._cache[key] = hit
        return hit


def _fan_rotation(rot: tuple[float, ...], bearing: float, elevation: float) -> NDArray[np.float64]:
    """Body→tank rotation times a turn by ``bearing`` (about z) and ``elevation`` (about y)."""
    cb, sb = math.cos(bearing), math.sin(bearing)
    ce, se = math.cos(elevation), math.sin(elevation)
    # Rz(b) · Ry(e): columns are the beam's forward, right and down axes in the body frame.
    m0, m1, m2, m3, m4, m5, m6, m7, m8 = (cb * ce, -sb, cb * se, sb * ce, cb, sb * se, -se, 0.0, ce)
    r0, r1, r2, r3, r4, r5, r6, r7, r8 = rot
    # rot · m written out (once per ping; a comprehension over indices costs twice as much).
    return np.array(
        [
            [r0 * m0 + r1 * m3 + r2 * m6, r0 * m1 + r1 * m4 + r2 * m7, r0 * m2 + r1 * m5 + r2 * m8],
            [r3 * m0 + r4 * m3 + r5 * m6, r3 * m1 + r4 * m4 + r5 * m7, r3 * m2 + r4 * m5 + r5 * m8],
            [r6 * m0 + r7 * m3 + r8 * m6, r6 * m1 + r7 * m4 + r8 * m7, r6 * m2 + r7 * m5 + r8 * m8],
        ]
    )


def _deposit(pos: NDArray[np.float64], level: NDArray[np.float64], n: int) -> NDArray[np.float64]:
    """Intensity per sample (length n + 1) from point deposits at fractional sample ``pos``.

    The linear split between the two neighbouring samples keeps sub-sample information.
    ``pos`` and ``level`` are the caller's scratch arrays and are overwritten. Deposits are
    accumulated lower halves first, then upper halves, each in input order (``bincount``).
    """
    m = pos.shape[0]
    inside = pos < n - 1
    if not inside.all():
        level[~inside] = 0.0  # past the last sample pair: no echo
    np.minimum(pos, n - 1.5, out=pos)
    idx = np.empty(2 * m, dtype=np.int64)
    wts = np.empty(2 * m)
    lower_i, upper_i = idx[:m], idx[m:]
    np.copyto(lower_i, pos, casting="unsafe")  # truncation towards zero, as astype(int64)
    np.add(lower_i, 1, out=upper_i)
    lower, upper = wts[:m], wts[m:]
    np.subtract(pos, lower_i, out=upper)
    upper *= level
    np.subtract(level, upper, out=lower)
    # With weights, bincount sums in float64 (numpy's stubs type it as integer counts).
    out: NDArray[np.float64] = np.bincount(idx, wts, minlength=n + 1)  # type: ignore[assignment]
    return out
