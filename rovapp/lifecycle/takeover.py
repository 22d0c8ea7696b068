"""The pilot-takeover watch: RC_CHANNELS values on rovapp's channels that rovapp did not send.

ArduSub applies RC override and a GCS's MANUAL_CONTROL alike (last writer wins) and reports the
result in RC_CHANNELS; nothing else tells a companion that a pilot is at the sticks (measured on
the real firmware: ``../shared/ardusub/README.md``). So the watch remembers every frame rovapp
sent (``history_s``) and judges each RC_CHANNELS sample: on a channel rovapp drives, a value
within ``tolerance_us`` of one of rovapp's recent values is rovapp's; any other is a *pilot
sample*. Centred sticks count too: a GCS joystick at rest still sends MANUAL_CONTROL at 25 Hz,
ArduSub applies it like any input, and two writers on one channel fight (measured in lockstep:
rovapp's yaw authority fell to 0.29 of nominal and the dead-thruster check disarmed the
vehicle). Such samples (within 30 µs of 1500) are also counted as :attr:`neutral_interference`,
and the takeover's detail says "centred", so the operator knows to disable the GCS joystick
while rovapp drives.

The first pilot sample makes the watch :attr:`~PilotWatch.suspect`: the output stage holds its
frames back for ``confirm_window_s``, so the autopilot's next samples carry the pilot's input
alone (rovapp's last value is still applied meanwhile: holding back costs nothing). A second
pilot sample inside that window (``confirm_samples``) confirms the takeover; without it the
suspicion lapses and rovapp carries on.

Pure and synchronous: the lifecycle controller feeds it.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Mapping, Sequence

from rovapp.lifecycle.config import TakeoverConfig

__all__ = ["PilotWatch"]

_NEUTRAL = 1500
#: How close to 1500 a pilot's value is called centred in the takeover's detail (ArduSub's
#: own stick dead zone is 30-40 µs).
_CENTRED_US = 30
#: RC_CHANNELS values that carry no reading (UINT16_MAX: unused; 0: no input on the channel).
_NO_VALUE = frozenset({0, 65535})


class PilotWatch:
    """Judges RC_CHANNELS samples against rovapp's own recent frames.

    Args:
        config: ``[app.takeover]``.
        channels: the channels rovapp drives (1-based), by name (``{"surge": 5, ...}``).
    """

    def __init__(self, config: TakeoverConfig, channels: Mapping[str, int]) -> None:
        self.config = config
        self.channels = tuple(sorted(set(channels.values())))
        self._fields = tuple(f"chan{c}_raw" for c in self.channels)
        self._sent: deque[tuple[float, tuple[int, ...]]] = deque()
        self._pilot: deque[float] = deque()
        self._suspect_since: float | None = None
        #: The sample that confirmed a takeover (``"ch5=1660"``), or ``None``.
        self.confirmed: str | None = None
        self.pilot_samples = 0
        self.neutral_interference = 0
        self.samples = 0
        #: Suspicions that lapsed without confirmation.
        self.lapsed = 0

    def reset(self) -> None:
        """Forget everything: rovapp (re)engages, earlier frames and samples do not count."""
        self._sent.clear()
        self._pilot.clear()
        self._suspect_since = None
        self.confirmed = None

    def sent(self, values: Sequence[int], now: float) -> None:
        """Remember one RC_CHANNELS_OVERRIDE rovapp sent (18 values, 65535 untouched)."""
        frame = tuple(values[c - 1] for c in self.channels)
        if any(v in _NO_VALUE for v in frame):
            return  # a release: nothing rovapp would see reported as its own
        self._sent.append((now, frame))
        horizon = now - self.config.history_s
        while self._sent and self._sent[0][0] < horizon:
            self._sent.popleft()

    def suspect(self, now: float) -> bool:
        """True while a pilot sample waits for confirmation (rovapp holds its frames back)."""
        since = self._suspect_since
        if since is None:
            return False
        if now - since > self.config.confirm_window_s:
            self._suspect_since = None
            self._pilot.clear()
            self.lapsed += 1
            return False
        return True

    def offer(self, fields: Mapping[str, float], now: float) -> str | None:
        """Judge one RC_CHANNELS sample; returns the takeover's detail once confirmed."""
        if self.confirmed is not None:
            return self.confirmed
        if not self._sent:
            return None  # rovapp has not sent yet: nothing to tell its values from
        self.samples += 1
        cfg = self.config
        foreign: list[tuple[int, int]] = []  # (channel, value) rovapp did not send
        for index, (channel, name) in enumerate(zip(self.channels, self._fields, strict=True)):
            raw = fields.get(name)
            if raw is None or not math.isfinite(raw) or int(raw) in _NO_VALUE:
                continue
            value = int(raw)
            # newest first: the autopilot reports what it got a few frames ago
            recent = reversed(self._sent)
            if not any(abs(value - frame[index]) <= cfg.tolerance_us for _, frame in recent):
                foreign.append((channel, value))
        if not foreign:
            self.suspect(now)  # lets a stale suspicion lapse
            return None
        # The pilot's strongest input names the takeover (a forward push also centres yaw).
        channel, value = max(foreign, key=lambda cv: abs(cv[1] - _NEUTRAL))
        pilot = f"ch{channel}={value}"
        if abs(value - _NEUTRAL) <= _CENTRED_US:
            pilot += " (centred: a GCS joystick at rest)"
            self.neutral_interference += 1
        self.pilot_samples += 1
        if not self.suspect(now):
            self._suspect_since = now
        self._pilot.append(now)
        if len(self._pilot) >= cfg.confirm_samples:
            self.confirmed = pilot
        return self.confirmed
