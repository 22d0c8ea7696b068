"""Sans-I/O Ping1D echosounder core answering the real Ping protocol from a simulated reading."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any, Protocol

import numpy as np
from brping import definitions as d

from rovapp.ping_protocol import PING1D_DEFINITIONS
from rovapp.sim.ping_devices.base import PingDeviceCore

__all__ = ["Ping1DDevice", "Ping1DReadingLike", "Ping1DSource"]

#: Samples in a Ping1D profile message (firmware 3.x sends 200).
PROFILE_SAMPLES = 200
#: The Ping1D's working limits (datasheet: 0.5-30 m).
MIN_RANGE_MM = 500
MAX_RANGE_MM = 30_000


class Ping1DReadingLike(Protocol):
    """One simulated Ping1D measurement (``rovapp.sim.sensor_models.Ping1DReading``)."""

    @property
    def distance_m(self) -> float: ...  # noqa: D102
    @property
    def confidence(self) -> float: ...  # noqa: D102
    @property
    def valid(self) -> bool: ...  # noqa: D102


class Ping1DSource(Protocol):
    """Where readings come from: :class:`rovapp.sim.engine.Simulation` satisfies this."""

    def ping1d(self) -> Ping1DReadingLike:
        """Take one measurement now."""
        ...


class Ping1DDevice(PingDeviceCore):
    """A Ping1D (firmware 3.29) driven by a simulation.

    It pings every ``ping_interval`` ms while pinging is enabled; requests are answered with the
    latest measurement, as the real device does. ``continuous_start(1300)`` streams profiles.

    Args:
        source: the simulation that measures.
        device_id: ``src_device_id`` of every reply.
        seed: seed of the profile's noise floor.
    """

    def __init__(self, source: Ping1DSource, *, device_id: int = 1, seed: int = 0) -> None:
        super().__init__(
            PING1D_DEFINITIONS, device_id=device_id, device_type=1, firmware=(3, 29, 0)
        )
        self._source = source
        self._rng = np.random.default_rng(seed)
        self.speed_of_sound = 1_500_000  # mm/s
        self.scan_start = 0
        self.scan_length = 10_000
        self.mode_auto = 1
        self.ping_interval = 100  # ms
        self.gain_setting = 0
        self.ping_enabled = 1
        self.ping_number = 0
        self._distance_mm = 0
        self._confidence = 0
        self._last_ping: float | None = None
        self._streaming: set[int] = set()

    @property
    def transmit_duration(self) -> int:
        """Pulse length in µs; the firmware lengthens it with the range."""
        return _clamp(self.scan_length / 40, 40, 500)

    def _is_reply_id(self, msg_id: int) -> bool:
        return 1200 <= msg_id <= 1300 or super()._is_reply_id(msg_id)

    def _measure(self, now: float) -> bool:
        """Take a new measurement if one is due; return whether one was taken."""
        interval = self.ping_interval / 1000.0
        due = self._last_ping is None or now - self._last_ping >= interval - 1e-9
        if not (self.ping_enabled and due):
            return False
        self._last_ping = now
        self.ping_number += 1
        reading = self._source.ping1d()
        mm = round(reading.distance_m * 1000.0)
        if self.mode_auto:
            # auto mode keeps the target in the middle part of the window, as the firmware does
            self.scan_start = 0
            self.scan_length = _clamp(math.ceil(mm * 1.5 / 1000.0) * 1000, 2000, MAX_RANGE_MM)
        inside = self.scan_start <= mm <= self.scan_start + self.scan_length
        if reading.valid and inside and MIN_RANGE_MM <= mm <= MAX_RANGE_MM:
            self._distance_mm, self._confidence = mm, _clamp(reading.confidence, 0, 100)
        else:
            self._confidence = 0
        return True

    def _profile(self) -> bytes:
        samples = np.arange(PROFILE_SAMPLES) + 0.5
        depth = self.scan_start + samples * self.scan_length / PROFILE_SAMPLES
        floor = self._rng.normal(12.0, 4.0, PROFILE_SAMPLES)
        width = max(self.scan_length / PROFILE_SAMPLES * 1.5, self.transmit_duration * 0.75)
        peak = 2.4 * self._confidence * np.exp(-0.5 * ((depth - self._distance_mm) / width) ** 2)
        return bytes(np.clip(floor + peak, 0, 255).astype(np.uint8))

    def _fields(self) -> dict[str, Any]:
        return {
            "distance": self._distance_mm,
            "confidence": self._confidence,
            "transmit_duration": self.transmit_duration,
            "ping_number": self.ping_number,
            "scan_start": self.scan_start,
            "scan_length": self.scan_length,
            "gain_setting": self.gain_setting,
        }

    def _values(self, requested_id: int) -> dict[str, Any] | None:
        """The fields of a "get" message, or None for one this device does not send.

        Only the requested message is built: the app asks for a distance ten times a simulated
        second, and building all sixteen answers for each request was a fifth of its cost.
        """
        if requested_id == d.PING1D_DISTANCE_SIMPLE:
            return {"distance": self._distance_mm, "confidence": self._confidence}
        if requested_id == d.PING1D_DISTANCE:
            return self._fields()
        if requested_id == d.PING1D_FIRMWARE_VERSION:
            return {
                "device_type": 1,
                "device_model": 1,
                "firmware_version_major": 3,
                "firmware_version_minor": 29,
            }
        if requested_id == d.PING1D_DEVICE_ID:
            return {"device_id": self.device_id}
        if requested_id == d.PING1D_VOLTAGE_5:
            return {"voltage_5": 5000}
        if requested_id == d.PING1D_SPEED_OF_SOUND:
            return {"speed_of_sound": self.speed_of_sound}
        if requested_id == d.PING1D_RANGE:
            return {"scan_start": self.scan_start, "scan_length": self.scan_length}
        if requested_id == d.PING1D_MODE_AUTO:
            return {"mode_auto": self.mode_auto}
        if requested_id == d.PING1D_PING_INTERVAL:
            return {"ping_interval": self.ping_interval}
        if requested_id == d.PING1D_GAIN_SETTING:
            return {"gain_setting": self.gain_setting}
        if requested_id == d.PING1D_TRANSMIT_DURATION:
            return {"transmit_duration": self.transmit_duration}
        if requested_id == d.PING1D_GENERAL_INFO:
            return {
                "firmware_version_major": 3,
                "firmware_version_minor": 29,
                "voltage_5": 5000,
                "ping_interval": self.ping_interval,
                "gain_setting": self.gain_setting,
                "mode_auto": self.mode_auto,
            }
        if requested_id == d.PING1D_PROCESSOR_TEMPERATURE:
            return {"processor_temperature": 3650}
        if requested_id == d.PING1D_PCB_TEMPERATURE:
            return {"pcb_temperature": 2810}
        if requested_id == d.PING1D_PING_ENABLE:
            return {"ping_enabled": self.ping_enabled}
        return None

    def _reply(self, requested_id: int, now: float) -> bool:
        if requested_id in (d.PING1D_DISTANCE_SIMPLE, d.PING1D_DISTANCE, d.PING1D_PROFILE):
            self._measure(now)
        if requested_id == d.PING1D_PROFILE:
            self._send(requested_id, {**self._fields(), "profile_data": self._profile()}, now)
            return True
        values = self._values(requested_id)
        if values is None:
            return False
        self._send(requested_id, values, now)
        return True

    def _command(self, msg_id: int, fields: Mapping[str, Any], now: float) -> None:
        if msg_id == d.PING1D_SET_DEVICE_ID:
            self.device_id = int(fields["device_id"])
        elif msg_id == d.PING1D_SET_RANGE:
            start, length = int(fields["scan_start"]), int(fields["scan_length"])
            if length < 1000:  # the firmware's minimum scan length
                self._nack(msg_id, "scan_length below 1000 mm", now)
                return
            self.scan_start, self.scan_length, self.mode_auto = start, length, 0
        elif msg_id == d.PING1D_SET_SPEED_OF_SOUND:
            self.speed_of_sound = int(fields["speed_of_sound"])
        elif msg_id == d.PING1D_SET_MODE_AUTO:
            self.mode_auto = 1 if fields["mode_auto"] else 0
        elif msg_id == d.PING1D_SET_PING_INTERVAL:
            self.ping_interval = max(10, int(fields["ping_interval"]))
        elif msg_id == d.PING1D_SET_GAIN_SETTING:
            self.gain_setting = min(6, int(fields["gain_setting"]))
        elif msg_id == d.PING1D_SET_PING_ENABLE:
            self.ping_enabled = 1 if fields["ping_enabled"] else 0
        elif msg_id == d.PING1D_CONTINUOUS_START:
            self._streaming.add(int(fields["id"]))
        elif msg_id == d.PING1D_CONTINUOUS_STOP:
            self._streaming.discard(int(fields["id"]))
        else:
            self._nack(msg_id, "not supported", now)
            return
        self._send(d.COMMON_ACK, {"acked_id": msg_id}, now)

    def _periodic(self, now: float) -> None:
        if self._streaming and self._measure(now):
            for msg_id in sorted(self._streaming):
                self._reply(msg_id, now)


def _clamp(value: Any, lo: int, hi: int) -> int:
    # int(np.clip(value, lo, hi)) on a scalar, without numpy's per-call overhead.
    return int(min(max(value, lo), hi))
