"""Sans-I/O Ping360 scanning-sonar core: ``transducer`` in, ``device_data`` with a profile out."""

from __future__ import annotations

import heapq
import struct
from collections.abc import Mapping
from typing import Any, Final, Protocol

import numpy as np
import numpy.typing as npt
from brping import definitions as d

from rovapp.ping_protocol import PING360_DEFINITIONS
from rovapp.sim.ping_devices.base import HOST_ID, PingDeviceCore

__all__ = ["Ping360Device", "Ping360Source"]

#: Gradians per turn.
GRADIANS = 400
#: Time the head needs per gradian of travel (stepper at ~0.9°/step; approximate).
MOTOR_S_PER_GRAD = 0.0008
#: Fixed processing and serial time per ping.
PING_OVERHEAD_S = 0.004
#: Frame header and the fixed part of ``device_data`` (ping-protocol: BBHHHHHH, then the data).
_DEVICE_DATA_HEAD: Final = struct.Struct("<2sHHBBBBHHHHHH")
_DEVICE_DATA_FIXED: Final = struct.calcsize("<BBHHHHHH")
_CHECKSUM: Final = struct.Struct("<H")


class Ping360Source(Protocol):
    """Where echo profiles come from: :class:`rovapp.sim.engine.Simulation` satisfies this."""

    def ping360(
        self,
        angle_grad: int,
        *,
        sample_period_ticks: int,
        number_of_samples: int,
        gain_setting: int,
        transmit_frequency_khz: int = 750,
        speed_of_sound: float = 1500.0,
    ) -> npt.NDArray[np.uint8]:
        """Transmit at ``angle_grad`` and return the sampled echo intensities."""
        ...


class Ping360Device(PingDeviceCore):
    """A Ping360 (firmware 3.3) driven by a simulation.

    A ``transducer`` message with ``transmit=1`` moves the head to the angle, pings, and answers
    with ``device_data`` carrying the profile once the head would have moved and listened
    (``|Δangle|`` × 0.8 ms + the listening time + 4 ms). With ``transmit=0`` it only stores the
    settings and answers with ``device_data`` without samples. Parameters are clamped to the
    ranges of the protocol definition.

    Args:
        source: the simulation that produces echoes.
        device_id: ``src_device_id`` of every reply.
        speed_of_sound: m/s used to turn sample times into ranges (the device does not know it;
            the host does, and so must the simulation).
    """

    def __init__(
        self, source: Ping360Source, *, device_id: int = 2, speed_of_sound: float = 1500.0
    ) -> None:
        super().__init__(
            PING360_DEFINITIONS, device_id=device_id, device_type=2, firmware=(3, 3, 0)
        )
        self._source = source
        self._speed_of_sound = speed_of_sound
        self.mode = 1
        self.gain_setting = 0
        self.angle = 0
        self.transmit_duration = 32
        self.sample_period = 80
        self.transmit_frequency = 740
        self.number_of_samples = 1200
        self._busy_until = -1.0
        # auto_transmit: (start, stop, num_steps, delay s) while scanning on its own
        self._auto: tuple[int, int, int, float] | None = None
        self._auto_next = 0.0
        self._auto_angle = 0
        #: Pings transmitted so far.
        self.pings = 0

    def _is_reply_id(self, msg_id: int) -> bool:
        return msg_id == d.PING360_DEVICE_DATA or super()._is_reply_id(msg_id)

    def _state(self) -> dict[str, Any]:
        return {
            "mode": self.mode,
            "gain_setting": self.gain_setting,
            "angle": self.angle,
            "transmit_duration": self.transmit_duration,
            "sample_period": self.sample_period,
            "transmit_frequency": self.transmit_frequency,
            "number_of_samples": self.number_of_samples,
        }

    def _reply(self, requested_id: int, now: float) -> bool:
        if requested_id != d.PING360_DEVICE_DATA:
            return False
        self._send(d.PING360_DEVICE_DATA, {**self._state(), "data": b""}, now)
        return True

    def _command(self, msg_id: int, fields: Mapping[str, Any], now: float) -> None:
        if msg_id == d.PING360_TRANSDUCER:
            self._auto = None  # any transducer command ends an automatic scan
            self._transducer(fields, now)
        elif msg_id == d.PING360_AUTO_TRANSMIT:
            self._auto_transmit(fields, now)
        elif msg_id == d.PING360_MOTOR_OFF:
            self._auto = None
            self._send(d.COMMON_ACK, {"acked_id": msg_id}, now)
        elif msg_id == d.PING360_SET_DEVICE_ID:
            self.device_id = int(fields["id"])
            self._send(d.COMMON_ACK, {"acked_id": msg_id}, now)
        elif msg_id == d.PING360_RESET:
            pass  # the real head reboots silently
        else:
            self._nack(msg_id, "not supported", now)

    def _settings(self, fields: Mapping[str, Any]) -> None:
        self.gain_setting = _clamp(fields["gain_setting"], 0, 2)
        self.transmit_duration = _clamp(fields["transmit_duration"], 1, 1000)
        self.sample_period = _clamp(fields["sample_period"], 80, 40_000)
        self.transmit_frequency = _clamp(fields["transmit_frequency"], 500, 1000)
        self.number_of_samples = _clamp(fields["number_of_samples"], 200, 1200)

    def _ping(self, angle: int, now: float) -> tuple[bytes, float]:
        """Move to ``angle``, ping; return the profile and the time the reply is ready."""
        profile, done = self._ping_array(angle, now)
        return profile.tobytes(), done

    def _ping_array(self, angle: int, now: float) -> tuple[npt.NDArray[np.uint8], float]:
        """:meth:`_ping` with the profile as the uint8 array it is sent from."""
        travel = abs(angle - self.angle)
        travel = min(travel, GRADIANS - travel)
        self.angle = angle
        listen = self.number_of_samples * self.sample_period * 25e-9
        start = max(now, self._busy_until)
        done = start + travel * MOTOR_S_PER_GRAD + listen + PING_OVERHEAD_S
        self._busy_until = done
        profile = self._source.ping360(
            angle,
            sample_period_ticks=self.sample_period,
            number_of_samples=self.number_of_samples,
            gain_setting=self.gain_setting,
            transmit_frequency_khz=self.transmit_frequency,
            speed_of_sound=self._speed_of_sound,
        )
        self.pings += 1
        return np.asarray(profile, dtype=np.uint8), done

    def _auto_transmit(self, fields: Mapping[str, Any], now: float) -> None:
        self._settings(fields)
        start = int(fields["start_angle"]) % GRADIANS
        stop = int(fields["stop_angle"]) % GRADIANS
        steps = _clamp(fields["num_steps"], 1, 10)
        delay = _clamp(fields["delay"], 0, 100) / 1000.0
        self._auto = (start, stop, steps, delay)
        self._auto_angle = start
        self._auto_next = now

    def _periodic(self, now: float) -> None:
        # automatic scan: start → stop in num_steps, then from start again (one direction)
        if self._auto is None or now + 1e-9 < self._auto_next:
            return
        start, stop, steps, delay = self._auto
        data, done = self._ping(self._auto_angle, now)
        fields = {
            **self._state(),
            "start_angle": start,
            "stop_angle": stop,
            "num_steps": steps,
            "delay": round(delay * 1000),
            "data": data,
        }
        self._send(d.PING360_AUTO_DEVICE_DATA, fields, done)
        span = (stop - start) % GRADIANS or GRADIANS
        offset = (self._auto_angle - start) % GRADIANS + steps
        self._auto_angle = (start + (offset if offset <= span else 0)) % GRADIANS
        self._auto_next = done + delay

    def _transducer(self, fields: Mapping[str, Any], now: float) -> None:
        # brping sends mode=0 ("reserved") with transmit=1; the device works in mode 1 anyway
        self._settings(fields)
        new_angle = int(fields["angle"]) % GRADIANS
        if not fields["transmit"]:
            self.angle = new_angle
            self._send(d.PING360_DEVICE_DATA, {**self._state(), "data": b""}, now)
            return
        profile, done = self._ping_array(new_angle, now)
        self._send_device_data(profile, done)

    def _send_device_data(self, profile: npt.NDArray[np.uint8], at: float) -> None:
        """Queue ``device_data`` with ``profile``: the frame ``_send`` would encode, made directly.

        One struct for the header and the fixed fields, the checksum as the header's byte sum
        plus the profile's (summed by numpy on the array, ~1 µs, where ``sum`` over 1200 bytes
        takes ~5 µs), and no field dictionaries: 25 of these a simulated second in the demo.
        tests/sim/test_fast_paths.py compares the bytes with ``encode_message``'s.
        """
        data = profile.tobytes()
        head = _DEVICE_DATA_HEAD.pack(
            b"BR",
            _DEVICE_DATA_FIXED + len(data),
            d.PING360_DEVICE_DATA,
            self.device_id,
            HOST_ID,
            self.mode,
            self.gain_setting,
            self.angle,
            self.transmit_duration,
            self.sample_period,
            self.transmit_frequency,
            self.number_of_samples,
            len(data),
        )
        checksum = (sum(head) + int(profile.sum())) & 0xFFFF
        frame = b"".join((head, data, _CHECKSUM.pack(checksum)))
        heapq.heappush(self._queue, (at, next(self._order), frame))


def _clamp(value: Any, lo: int, hi: int) -> int:
    # int(np.clip(value, lo, hi)) on a scalar, without numpy's per-call overhead (every ping
    # decodes five of these; np.clip on a scalar costs ~5 µs).
    return int(min(max(value, lo), hi))
