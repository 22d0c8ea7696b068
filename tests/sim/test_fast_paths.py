"""The hot paths written for speed compute exactly what their straightforward form computes.

``Ping360Model.profile`` and ``World.cast`` run ~25 times a simulated second in ``rovapp demo``;
they were rewritten with fewer numpy calls (in-place arithmetic, flat takes, a lookup table),
on the promise that every value comes from the same floating-point operations in the same
order, so a seeded lockstep run is bit-identical. The references below are the plain versions
(as they were before the rewrite); the tests compare bytes, not tolerances.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.typing import NDArray

from rovapp.sim import SimConfig, Simulation, StartPose
from rovapp.sim.config import BoxObstacle, CylinderObstacle
from rovapp.sim.sensor_models.beams import sensor_origin
from rovapp.sim.sensor_models.ping360 import _DB, _TICK_S, Ping360Model
from rovapp.sim.world import SURFACE, RayHits, World, _ray_box, _ray_cylinder


def _reference_cast(
    world: World, origin: tuple[float, float, float], dirs: NDArray[np.float64]
) -> RayHits:
    ox, oy, oz = origin
    k = dirs.shape[0]
    if oz < 0.0 or not (0.0 <= ox <= world.length and 0.0 <= oy <= world.width):
        return RayHits(np.full(k, np.inf), np.zeros(k, np.int64), np.zeros(k))
    d = np.where(dirs == 0.0, 1e-300, dirs)
    inv = 1.0 / d
    o = np.array(origin)
    lo, hi = np.zeros(3), np.array([world.length, world.width, world.depth])
    t_ax = np.maximum((lo - o) * inv, (hi - o) * inv)
    t = t_ax.min(axis=1)
    axis = t_ax.argmin(axis=1)
    comp = d[np.arange(k), axis]
    surf = np.array([3, 1, 4, 2, SURFACE, 5], dtype=np.int64)[2 * axis + (comp > 0.0)]
    cos_i = np.abs(comp)
    for sid, blo, bhi in world.boxes:
        tb, cb = _ray_box(origin, d, blo, bhi)
        closer = tb < t
        t, surf, cos_i = (
            np.where(closer, tb, t),
            np.where(closer, sid, surf),
            np.where(closer, cb, cos_i),
        )
    for sid, cx, cy, rad, top, bot in world.cylinders:
        tc, cc = _ray_cylinder(origin, d, cx, cy, rad, top, bot)
        closer = tc < t
        t, surf, cos_i = (
            np.where(closer, tc, t),
            np.where(closer, sid, surf),
            np.where(closer, cc, cos_i),
        )
    return RayHits(t, surf, cos_i)


def _reference_fan_rotation(rot: tuple[float, ...], b: float, e: float) -> NDArray[np.float64]:
    cb, sb, ce, se = math.cos(b), math.sin(b), math.cos(e), math.sin(e)
    m = (cb * ce, -sb, cb * se, sb * ce, cb, sb * se, -se, 0.0, ce)
    return np.array(
        [
            [
                rot[3 * i] * m[j] + rot[3 * i + 1] * m[3 + j] + rot[3 * i + 2] * m[6 + j]
                for j in range(3)
            ]
            for i in range(3)
        ]
    )


def _reference_deposit(
    pos: NDArray[np.float64], level: NDArray[np.float64], n: int
) -> NDArray[np.float64]:
    level = np.where(pos < n - 1, level, 0.0)
    pos = np.minimum(pos, n - 1.5)
    i = pos.astype(np.int64)
    upper = level * (pos - i)
    out: NDArray[np.float64] = np.bincount(
        np.concatenate((i, i + 1)), np.concatenate((level - upper, upper)), minlength=n + 1
    )
    return out


def _reference_counts(
    m: Ping360Model,
    world: World,
    position: tuple[float, float, float],
    rot: tuple[float, ...],
    angle: int,
    ticks: int,
    n: int,
    gain: int,
    freq: float,
    c_host: float,
) -> NDArray[np.float64]:
    cfg = m.cfg
    origin = sensor_origin(position, rot, cfg.position_m)
    fan, w = m._fan(freq)
    shift = m.rng.random(2) - 0.5
    scale = 750.0 / freq
    b = m.head_bearing_rad(angle) + math.radians(
        shift[0] * m._cell_h * cfg.beam_width_h_deg * scale
    )
    e = math.radians(shift[1] * m._cell_v * cfg.beam_width_v_deg * scale)
    hits = _reference_cast(world, origin, fan @ _reference_fan_rotation(rot, b, e).T)
    dr = m.c * ticks * _TICK_S / 2.0
    alpha = cfg.absorption_db_per_m * (freq / 750.0) ** 1.5
    finite = np.isfinite(hits.distance)
    r = np.where(finite, hits.distance, 0.0)
    refl = np.where(hits.surface == SURFACE, 0.05, m.reflectivity)
    rr = np.maximum(r, 0.05)
    cos_i = hits.cos_incidence
    atten = np.exp((-alpha * _DB) * rr)
    level = np.where(finite, w * refl * cos_i / (rr * rr) * atten, 0.0)
    c2 = cos_i * cos_i
    positions = [r / dr, 2.0 * r / dr]
    weights = [level, level * (m._mp_gain * c2 * c2) * atten]
    if cfg.clutter_per_m > 0.0:
        k = int(m.rng.poisson(cfg.clutter_per_m * n * dr))
        if k:
            positions.append(m.rng.random(k) * (n - 1))
            weights.append(np.exp(_DB * (cfg.clutter_level_db + 8.0 * m.rng.standard_normal(k))))
    signal = _reference_deposit(np.concatenate(positions), np.concatenate(weights), n)
    pulse, kernel, ring, floor = m._cached(ticks, n, dr, c_host)
    draws = m.rng.standard_exponential(2 * (n + 1))
    noise = draws[n + 1 :]
    if cfg.speckle:
        signal = signal * draws[: n + 1]
    if pulse > 1:
        signal = np.convolve(signal, kernel)
        noise = np.convolve(noise, kernel)
    total = signal[:n] * m._source + ring + floor * noise[:n]
    out: NDArray[np.float64] = np.log10(total) * (10.0 / cfg.db_per_count) + (
        ((gain - 1) * cfg.gain_step_db - cfg.noise_floor_db + 10.0) / cfg.db_per_count
    )
    return out


def _pair(obstacles: bool, **sensor: object) -> tuple[Simulation, Simulation]:
    cfg = SimConfig(seed=3, start=StartPose(x_m=1.0, y_m=0.65, depth_m=1.5))
    if obstacles:
        tank = cfg.tank.model_copy(
            update={
                "obstacles": [
                    BoxObstacle(center_m=(2.0, 1.0, 1.0), size_m=(0.3, 0.3, 0.5)),
                    CylinderObstacle(
                        center_xy_m=(1.5, 1.5), radius_m=0.2, z_top_m=0.2, z_bottom_m=1.8
                    ),
                ]
            }
        )
        cfg = cfg.model_copy(update={"tank": tank})
    if sensor:
        ping360 = cfg.sensors.ping360.model_copy(update=sensor)
        cfg = cfg.model_copy(
            update={"sensors": cfg.sensors.model_copy(update={"ping360": ping360})}
        )
    return Simulation(cfg), Simulation(cfg)


@pytest.mark.parametrize(
    ("obstacles", "sensor"),
    [
        (False, {}),
        (True, {}),
        (False, {"speckle": False, "clutter_per_m": 0.0}),
        (False, {"clutter_per_m": 2.0}),  # clutter in most pings, some past the last sample
    ],
)
def test_profile_is_bit_identical_to_the_plain_form(
    obstacles: bool, sensor: dict[str, object]
) -> None:
    fast, plain = _pair(obstacles, **sensor)
    rs = np.random.default_rng(7)
    for _ in range(300):
        pwm = [int(x) for x in rs.integers(1300, 1700, 6)]
        for sim in (fast, plain):
            sim.set_motor_pwm(pwm)
            sim.step(3)
        angle = int(rs.integers(0, 400))
        ticks = int(rs.choice([80, 222, 500, 2000]))  # pulse of 1 sample at the longest period
        n = int(rs.choice([200, 600, 1200]))
        gain, freq = int(rs.integers(0, 3)), float(rs.choice([650, 750, 850]))
        fb, b = fast._body, plain._body
        args = (ticks, n, gain, freq, 1500.0)
        want = _reference_counts(plain._ping360, plain.world, (b.x, b.y, b.z), b.rot, angle, *args)
        if rs.random() < 0.5:
            # Before quantisation: every float must match, not only the counts it rounds to.
            got = fast._ping360.counts(fast.world, (fb.x, fb.y, fb.z), fb.rot, angle, *args)
            assert got.tobytes() == want.tobytes()
        else:
            profile = fast.ping360(
                angle,
                sample_period_ticks=ticks,
                number_of_samples=n,
                gain_setting=gain,
                transmit_frequency_khz=int(freq),
            )
            assert profile.dtype == np.uint8
            assert profile.tobytes() == np.clip(want, 0.0, 255.0).astype(np.uint8).tobytes()
    if obstacles:
        assert fast.world.boxes and fast.world.cylinders


def test_cast_matches_the_plain_form_and_flags_finite_hits() -> None:
    fast, _ = _pair(True)
    world = fast.world
    rs = np.random.default_rng(11)
    seen: set[int] = set()
    for _ in range(400):
        origin = (
            float(rs.uniform(0.0, world.length)),
            float(rs.uniform(0.0, world.width)),
            float(rs.uniform(0.0, world.depth)),
        )
        dirs = rs.standard_normal((85, 3))
        dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
        dirs[:5, 0] = 0.0  # axis-parallel components take the 1e-300 path
        got, want = world.cast(origin, dirs), _reference_cast(world, origin, dirs)
        assert got.distance.tobytes() == want.distance.tobytes()
        assert got.surface.tobytes() == want.surface.tobytes()
        assert got.cos_incidence.tobytes() == want.cos_incidence.tobytes()
        assert got.all_finite
        seen.update(int(s) for s in got.surface)
    assert {1, 2, 3, 4, 5, 6, 7, 8} <= seen  # every tank surface and both obstacles were hit
    above = world.cast((1.0, 1.0, -0.1), np.eye(3))
    assert not above.all_finite and np.isinf(above.distance).all()
