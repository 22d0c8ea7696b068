"""The hot paths written for speed compute exactly what their straightforward form computes.

``Ping360Model.profile`` and ``World.cast`` run ~25 times a simulated second in ``rovapp demo``,
the autopilot's motor mix and the thruster bank's PWM input 100 times. The first two were
rewritten with fewer numpy calls (in-place arithmetic, flat takes, a lookup table), the mix
written out term by term, the bank made to skip unchanged commands, on the promise that every
value comes from the same floating-point operations, so a seeded lockstep run is
bit-identical. The references below are the plain versions (as they were before the rewrite);
the tests compare bytes, not tolerances.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Sequence

import numpy as np
import pytest
from numpy.typing import NDArray
from pymavlink.dialects.v20 import ardupilotmega as M  # noqa: N812 (pymavlink's usual name)

from rovapp.sim import SimConfig, Simulation, StartPose
from rovapp.sim.autopilot import ArduSubEmulator, telemetry
from rovapp.sim.autopilot.framing import FAST_FRAMING, pack_unsigned
from rovapp.sim.autopilot.mixer import FACTORS, mix
from rovapp.sim.config import Bar30Config, BoxObstacle, CompassConfig, CylinderObstacle
from rovapp.sim.sensor_models.beams import sensor_origin
from rovapp.sim.sensor_models.nav import Bar30Model, CompassModel
from rovapp.sim.sensor_models.ping360 import _DB, _TICK_S, Ping360Model
from rovapp.sim.thrusters import T200Curve, ThrusterBank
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


def _reference_mix(*demand: float) -> list[float]:
    out = []
    for factors in FACTORS:
        u = sum(f * v for f, v in zip(factors, demand, strict=True))
        u = max(-1.0, min(1.0, u))
        out.append(1500.0 + 400.0 * u)
    return out


def test_mix_is_bit_identical_to_the_factor_table() -> None:
    rs = np.random.default_rng(13)
    # what the autopilot feeds it: stick steps of 1 µs in 400, controller outputs, exact
    # ±1 and ±0.5 sums at the clip edges, signed zeros, and values past the clip
    grid = [(c - 1500) / 400.0 for c in range(1100, 1901)]
    special = [0.0, -0.0, 1.0, -1.0, 0.5, -0.5, 0.25, 1.5, -2.0, 1e-300]
    for _ in range(20_000):
        pick = rs.integers(0, 3)
        if pick == 0:
            demand = [float(rs.choice(grid)) for _ in range(6)]
        elif pick == 1:
            demand = [float(v) for v in rs.uniform(-1.5, 1.5, 6)]
        else:
            demand = [float(rs.choice(special)) for _ in range(6)]
        got, want = mix(*demand), _reference_mix(*demand)
        assert [v.hex() for v in got] == [v.hex() for v in want], demand


class _PlainBank(ThrusterBank):
    """The thruster bank as it was: every command recomputes all six targets."""

    __slots__ = ()

    @property
    def voltage_v(self) -> float:
        return self._curve.voltage_v

    @voltage_v.setter
    def voltage_v(self, value: float) -> None:
        self._curve = T200Curve(value)
        self.set_pwm(self._pwm)

    def set_pwm(self, pwm: Sequence[float]) -> None:
        lo, hi = self.pwm_limits_us
        curve = self._curve
        for i in range(6):
            p = min(max(float(pwm[i]), lo), hi)
            self._pwm[i] = p
            if self._reversed[i]:
                self._target[i] = -curve.thrust_n(3000.0 - p)
            else:
                self._target[i] = curve.thrust_n(p)


def test_thruster_bank_skipping_unchanged_commands_is_bit_identical() -> None:
    rs = np.random.default_rng(17)
    fast, plain = (
        cls(15.5, 0.05, (1, 3, 5), (1100.0, 1900.0)) for cls in (ThrusterBank, _PlainBank)
    )
    for bank in (fast, plain):
        bank.reset()
    pwm = [1500.0] * 6
    for step in range(5_000):
        for i in range(6):
            if rs.random() < 0.3:  # most motors keep their command from one tick to the next
                pwm[i] = float(rs.choice([1500.0, 1530.0, 1050.0, 1950.0, rs.uniform(1000, 2000)]))
        action = rs.random()
        for bank in (fast, plain):
            if action < 0.01:
                bank.voltage_v = 12.0 + step % 7
            elif action < 0.015:
                bank.reset()
            bank.set_pwm(pwm)
        wrench_fast, wrench_plain = fast.update(0.01), plain.update(0.01)
        assert struct.pack("<6d", *wrench_fast) == struct.pack("<6d", *wrench_plain)
        assert fast.thrust_n == plain.thrust_n and fast.pwm == plain.pwm


class _CheckedEmulator(ArduSubEmulator):
    """Packs every frame both ways: the fast unsigned framing and pymavlink's own."""

    def __init__(self, sim: Simulation) -> None:
        super().__init__(sim, boot_time=0.0)
        self.frames: list[bytes] = []

    def send(self, msg: object) -> None:
        fast = pack_unsigned(self._mav, msg)
        assert fast == bytes(msg.pack(self._mav)), msg  # type: ignore[attr-defined]
        self.frames.append(fast)
        super().send(msg)


def test_unsigned_framing_is_byte_identical_to_pymavlink() -> None:
    assert FAST_FRAMING  # fastcrc is a dependency of the product, not optional here
    ap = _CheckedEmulator(Simulation(SimConfig(seed=2)))
    gcs = M.MAVLink(None, 255, 190)

    def feed(msg: object, now: float) -> None:
        ap.feed(bytes(msg.pack(gcs)), now)  # type: ignore[attr-defined]

    def command(now: float, cmd: int, *params: float) -> None:
        p = [*params, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0][:7]
        feed(M.MAVLink_command_long_message(1, 1, cmd, 0, *p), now)

    rs = np.random.default_rng(19)
    t = 0.0
    for step in range(1500):  # 15 s at 100 Hz: boot, arm, every mode, streams, parameters
        t = step * 0.01
        if step % 100 == 0:
            feed(M.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3), t)
        if step == 200:
            command(t, M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
            command(t, M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ATTITUDE, 20_000)
            command(t, M.MAV_CMD_GET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ATTITUDE)
            feed(M.MAVLink_param_request_list_message(1, 1), t)
            feed(M.MAVLink_request_data_stream_message(1, 1, 0, 10, 1), t)
        if step == 400:
            command(t, M.MAV_CMD_COMPONENT_ARM_DISARM, 1.0)
        if step in (500, 800, 1100):
            mode = {500: 19, 800: 2, 1100: 0}[step]
            command(t, M.MAV_CMD_DO_SET_MODE, 1.0, float(mode))
        if step >= 450 and step % 5 == 0:
            chans = [int(c) for c in rs.integers(1100, 1901, 8)]
            feed(M.MAVLink_rc_channels_override_message(1, 1, *chans), t)
        if step == 1400:
            command(t, M.MAV_CMD_COMPONENT_ARM_DISARM, 0.0)
        ap.tick(t)
    assert ap.drain() == ap.frames
    ids = {f[7] | f[8] << 8 | f[9] << 16 for f in ap.frames}
    assert {0, 1, 22, 30, 36, 65, 74, 77, 148, 244, 253, 250} <= ids
    # all-zero payloads keep one byte; arrays and trailing zeros truncate as pymavlink does
    for msg in (
        M.MAVLink_system_time_message(0, 0),
        M.MAVLink_statustext_message(0, b""),
        M.MAVLink_debug_vect_message(b"GT", 0, 0.0, 0.0, 0.0),
        telemetry.autopilot_version(),
    ):
        assert pack_unsigned(ap._mav, msg) == bytes(msg.pack(ap._mav))


def test_compass_and_bar30_block_draws_are_the_scalar_draws() -> None:
    rs = np.random.default_rng(23)
    for noise in ({}, {"temperature_noise_c": 0.0}, {"noise_std_pa": 0.0}):
        compass_cfg, bar30_cfg = CompassConfig(), Bar30Config(**noise)  # type: ignore[arg-type]
        compass = CompassModel(compass_cfg, np.random.default_rng(1))
        bar30 = Bar30Model(bar30_cfg, 101325.0, 997.0, 9.81, 15.0, np.random.default_rng(2))
        plain_compass, plain_bar30 = np.random.default_rng(1), np.random.default_rng(2)
        for _ in range(1000):  # several blocks of draws
            yaw = float(rs.uniform(-math.pi, math.pi))
            h = math.degrees(yaw) + compass_cfg.declination_deg + compass_cfg.bias_deg
            h = (h + plain_compass.normal(0.0, compass_cfg.noise_rms_deg)) % 360.0
            assert compass.measure(yaw).hex() == (0.0 if h >= 360.0 else h).hex()
            z = float(rs.uniform(-0.2, 3.0))
            got = bar30.measure((1.0, 1.0, z), (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0))
            depth = sensor_origin((1.0, 1.0, z), (1, 0, 0, 0, 1, 0, 0, 0, 1), bar30_cfg.position_m)
            p = 101325.0 + 997.0 * 9.81 * max(depth[2], 0.0)
            if bar30_cfg.noise_std_pa > 0.0:
                p += plain_bar30.normal(0.0, bar30_cfg.noise_std_pa)
            p = round(p / bar30_cfg.resolution_pa) * bar30_cfg.resolution_pa
            t = 15.0
            if bar30_cfg.temperature_noise_c > 0.0:
                t += plain_bar30.normal(0.0, bar30_cfg.temperature_noise_c)
            assert (got.pressure_pa.hex(), got.temperature_c) == (p.hex(), round(t, 2))
