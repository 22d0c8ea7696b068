"""Fast paths of the lockstep simulator compute exactly what their plain forms compute.

``Ping360Device._send_device_data`` frames ``device_data`` with one struct and a numpy byte sum
instead of ``encode_message`` over a dictionary of fields; ``Ping1DDevice._values`` builds only
the requested message instead of all sixteen; ``ModeController.update`` has its roll and yaw
loops written out; ``Ping1DModel.measure`` skips its masks when every ray hit. The references
below are the plain forms (as they were); the tests compare bytes and exact floats, not
tolerances. (The thruster bank's inlined curve is compared in ``test_fast_paths.py``.)
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from brping import definitions as d

from rovapp.ping_protocol import PING360_DEFINITIONS, encode_message
from rovapp.sim.autopilot.constants import Mode
from rovapp.sim.autopilot.control import (
    DEAD_ZONE,
    MAX_ANGLE,
    MAX_YAW_RATE,
    YAW_DEAD_ZONE,
    YAW_FF,
    YAW_KI,
    YAW_RELEASE_S,
    YAW_TC,
    YAW_TC_STOP,
    Axes,
    Estimate,
    ModeController,
    _wrap,
)
from rovapp.sim.config import SimConfig
from rovapp.sim.engine import Simulation
from rovapp.sim.ping_devices import Ping1DDevice, Ping360Device
from rovapp.sim.sensor_models.beams import sensor_origin
from rovapp.sim.sensor_models.ping1d import _ABSORPTION_DB_PER_M, _SOURCE_DB, Ping1DModel
from rovapp.sim.state import Ping1DReading
from rovapp.sim.world import World


class _NoSource:
    def ping360(self, angle_grad: int, **_: Any) -> Any:
        raise AssertionError("not pinged here")

    def ping1d(self) -> Ping1DReading:
        return Ping1DReading(3.217, 88, True)


def _plain_device_data(dev: Ping360Device, data: bytes) -> bytes:
    fields = {**dev._state(), "data": data}
    return encode_message(
        PING360_DEFINITIONS, d.PING360_DEVICE_DATA, fields, src=dev.device_id, dst=0
    )


@pytest.mark.parametrize("samples", [200, 777, 1200])
def test_device_data_frame_is_the_encoded_message(samples: int) -> None:
    rng = np.random.default_rng(samples)
    dev = Ping360Device(_NoSource(), device_id=7)
    for i in range(20):
        dev.mode, dev.gain_setting, dev.angle = 1, i % 3, (37 * i) % 400
        dev.transmit_duration, dev.sample_period = 1 + 41 * i, 80 + 997 * i
        dev.transmit_frequency, dev.number_of_samples = 500 + 25 * i, samples
        profile = rng.integers(0, 256, samples, dtype=np.uint8)
        if i == 0:
            profile[:] = 255  # the largest byte sum: the checksum wraps
        dev._send_device_data(profile, float(i))
        dev.tick(float(i))
        (out,) = dev.drain()
        assert out == _plain_device_data(dev, profile.tobytes())


def _plain_values(dev: Ping1DDevice) -> dict[int, dict[str, Any]]:
    # Ping1DDevice._reply's table as it was: every answer built for each request.
    return {
        d.PING1D_FIRMWARE_VERSION: {
            "device_type": 1,
            "device_model": 1,
            "firmware_version_major": 3,
            "firmware_version_minor": 29,
        },
        d.PING1D_DEVICE_ID: {"device_id": dev.device_id},
        d.PING1D_VOLTAGE_5: {"voltage_5": 5000},
        d.PING1D_SPEED_OF_SOUND: {"speed_of_sound": dev.speed_of_sound},
        d.PING1D_RANGE: {"scan_start": dev.scan_start, "scan_length": dev.scan_length},
        d.PING1D_MODE_AUTO: {"mode_auto": dev.mode_auto},
        d.PING1D_PING_INTERVAL: {"ping_interval": dev.ping_interval},
        d.PING1D_GAIN_SETTING: {"gain_setting": dev.gain_setting},
        d.PING1D_TRANSMIT_DURATION: {"transmit_duration": dev.transmit_duration},
        d.PING1D_GENERAL_INFO: {
            "firmware_version_major": 3,
            "firmware_version_minor": 29,
            "voltage_5": 5000,
            "ping_interval": dev.ping_interval,
            "gain_setting": dev.gain_setting,
            "mode_auto": dev.mode_auto,
        },
        d.PING1D_DISTANCE_SIMPLE: {"distance": dev._distance_mm, "confidence": dev._confidence},
        d.PING1D_DISTANCE: dev._fields(),
        d.PING1D_PROCESSOR_TEMPERATURE: {"processor_temperature": 3650},
        d.PING1D_PCB_TEMPERATURE: {"pcb_temperature": 2810},
        d.PING1D_PING_ENABLE: {"ping_enabled": dev.ping_enabled},
    }


def test_ping1d_answers_are_the_plain_table() -> None:
    dev = Ping1DDevice(_NoSource(), device_id=3, seed=1)
    dev._measure(0.0)
    dev.gain_setting, dev.ping_interval, dev.mode_auto = 4, 66, 0
    table = _plain_values(dev)
    for msg_id in range(1000, 1400):
        assert dev._values(msg_id) == table.get(msg_id), msg_id


def _dz(v: float, dz: float = DEAD_ZONE) -> float:
    if abs(v) <= dz:
        return 0.0
    return math.copysign((abs(v) - dz) / (1 - dz), v)


def _clip(v: float, lim: float = 1.0) -> float:
    return max(-lim, min(lim, v))


class _PlainController(ModeController):
    """ModeController.update as it was: a method per loop."""

    def update(self, mode: int, sticks: Axes, est: Estimate, dt: float) -> Axes:
        if mode in (Mode.MANUAL, Mode.ACRO):
            return sticks
        roll = self._plain_roll(sticks.roll, est)
        yaw = self._plain_yaw(sticks.yaw, est, dt)
        if mode == Mode.STABILIZE:
            throttle = sticks.throttle
        else:
            throttle = self._depth(mode, sticks.throttle, est, dt)
        return Axes(roll, 0.0, yaw, throttle, sticks.forward, sticks.lateral)

    def _plain_roll(self, stick: float, est: Estimate) -> float:
        target = _dz(stick) * MAX_ANGLE
        return _clip(self._kp_roll * (target - est.roll) - self._kd_roll * est.p, 0.5)

    def _plain_yaw(self, stick: float, est: Estimate, dt: float) -> float:
        demand = _dz(stick, YAW_DEAD_ZONE)
        if demand != 0.0:
            self._heading_target = None
            self._since_yaw = 0.0
            rate_target = demand * MAX_YAW_RATE
        else:
            self._since_yaw += dt
            if self._since_yaw < YAW_RELEASE_S:
                rate_target = 0.0
            else:
                if self._heading_target is None:
                    self._heading_target = est.yaw
                rate_target = self._kp_heading * _wrap(self._heading_target - est.yaw)
        prev = self._rate_cmd
        tc = YAW_TC_STOP if abs(rate_target) < abs(prev) else YAW_TC
        self._rate_cmd = prev + (rate_target - prev) * min(1.0, dt / tc)
        cmd = self._rate_cmd
        self._yaw_i = _clip(self._yaw_i + YAW_KI * (cmd - est.r) * dt, 0.3)
        return _clip(YAW_FF * cmd + self._kp_yaw_rate * (cmd - est.r) + self._yaw_i)


def test_mode_controller_update_is_the_plain_form() -> None:
    rs = np.random.default_rng(5)
    fast, plain = ModeController(), _PlainController()
    modes = [Mode.MANUAL, Mode.STABILIZE, Mode.ALT_HOLD, Mode.SURFACE]
    special = [0.0, -0.0, DEAD_ZONE, -DEAD_ZONE, YAW_DEAD_ZONE, 1.0, -1.0, 0.5, 0.02, 3.0]
    mode = Mode.ALT_HOLD
    for step in range(20_000):
        if rs.random() < 0.002:
            mode = modes[int(rs.integers(len(modes)))]
            fast.reset()
            plain.reset()

        def axis() -> float:
            return float(rs.choice(special)) if rs.random() < 0.3 else float(rs.uniform(-1, 1))

        sticks = Axes(axis(), axis(), axis(), axis(), axis(), axis())
        est = Estimate(
            *(float(x) for x in rs.normal(0.0, 0.3, 6)),
            alt=float(rs.uniform(-3, 0)),
            climb=float(rs.normal(0, 0.2)),
        )
        if step % 7 == 0:
            est = est._replace(r=0.0, yaw=float(rs.uniform(-math.pi, math.pi)))
        got, want = fast.update(mode, sticks, est, 0.01), plain.update(mode, sticks, est, 0.01)
        assert [v.hex() for v in got] == [v.hex() for v in want], (step, mode, sticks, est)
        assert fast.heading_target == plain.heading_target
        assert fast.alt_target == plain.alt_target


class _PlainPing1D(Ping1DModel):
    """Ping1DModel.measure as it was: masks built on every reading."""

    def measure(
        self, world: World, position: tuple[float, float, float], rot: tuple[float, ...]
    ) -> Ping1DReading:
        cfg = self.cfg
        origin = sensor_origin(position, rot, cfg.position_m)
        hits = world.cast(origin, self._fan @ np.asarray(rot).reshape(3, 3).T)
        r = hits.distance
        finite = np.isfinite(r)
        drop = self.rng.random() < cfg.dropout_probability
        if not finite.any() or drop:
            return Ping1DReading(0.0, 0, False)
        rr = np.where(finite, np.maximum(r, 0.05), np.inf)
        level_db = 10.0 * np.log10(
            self._w * np.maximum(hits.cos_incidence, 1e-6) / (rr * rr) + 1e-30
        ) - _ABSORPTION_DB_PER_M * np.where(finite, rr, 0.0)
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


def test_ping1d_readings_are_the_plain_form() -> None:
    sim = Simulation(SimConfig())
    cfg = SimConfig().sensors.ping1d.model_copy(update={"dropout_probability": 0.05})
    fast = Ping1DModel(cfg, np.random.default_rng(3))
    plain = _PlainPing1D(cfg, np.random.default_rng(3))
    rs = np.random.default_rng(4)
    tank = sim.config.tank
    outside = 0
    for i in range(3000):
        x = float(rs.uniform(-0.5, tank.length_x_m + 0.5))
        y = float(rs.uniform(-0.5, tank.width_y_m + 0.5))
        z = float(rs.uniform(-0.3, 2.5)) if i % 5 else -0.2  # above the water: no echo at all
        a, b, c = (float(v) for v in rs.normal(0.0, [0.2, 0.2, 3.0]))
        ca, sa, cb, sb, cc, sc = (
            math.cos(a),
            math.sin(a),
            math.cos(b),
            math.sin(b),
            math.cos(c),
            math.sin(c),
        )
        rot = (
            cc * cb, cc * sb * sa - sc * ca, cc * sb * ca + sc * sa,
            sc * cb, sc * sb * sa + cc * ca, sc * sb * ca - cc * sa,
            -sb, cb * sa, cb * ca,
        )  # fmt: skip
        outside += not (0 <= x <= tank.length_x_m and 0 <= y <= tank.width_y_m and z >= 0)
        assert fast.measure(sim.world, (x, y, z), rot) == plain.measure(sim.world, (x, y, z), rot)
    assert outside > 300  # both branches were taken
