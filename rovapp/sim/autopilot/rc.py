"""Pilot input as ArduSub sees it: RC override channels with expiry, MANUAL_CONTROL mapping."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Final

__all__ = ["NEUTRAL", "RcInput", "manual_control_to_channels"]

NEUTRAL: Final = 1500
#: Channels ArduSub reports and mixes from (RC_CHANNELS chancount).
CHANNELS: Final = 8
_IGNORE: Final = 65535
_RELEASE_HIGH: Final = 65534


def manual_control_to_channels(
    x: int,
    y: int,
    z: int,
    r: int,
    *,
    gain: float,
    thr_gain: float,
    s: int | None = None,
    t: int | None = None,
) -> list[int | None]:
    """Map a MANUAL_CONTROL packet to channel values 1..8 (``None`` = leave the channel alone).

    ``ArduSub/joystick.cpp`` ``transform_manual_control_to_rc_override``: x → ch5, y → ch6,
    r → ch4 as ``1500 + 0.4·gain·v``; z (0..1000, 500 neutral) → ch3 as
    ``1500 + 0.8·gain·thr_gain·(z − 500)``; the extension axes s/t → ch1/ch2 unscaled. ch7 and
    ch8 are set to neutral, which is what the contract's RC_CHANNELS shows.
    """
    k = 0.4 * gain
    kz = 0.8 * gain * thr_gain
    return [
        NEUTRAL + s if s is not None else NEUTRAL,
        NEUTRAL + t if t is not None else NEUTRAL,
        round(NEUTRAL + kz * (z - 500)),
        round(NEUTRAL + k * r),
        round(NEUTRAL + k * x),
        round(NEUTRAL + k * y),
        NEUTRAL,
        NEUTRAL,
    ]


class RcInput:
    """The eight input channels: override values that expire ``override_time`` s after arrival.

    An expired channel reads 1500 (the receiver's neutral, or no input at all). A *released*
    channel (0 in RC_CHANNELS_OVERRIDE) goes back to the receiver at once, i.e. 1500; without a
    receiver (the BlueROV2 case) there is nothing to go back to, and the real firmware keeps the
    channel's last override until it expires (measured on ArduSub 4.7 SITL with
    ``SIM_RC_FAIL=1``: released at t, the old value stayed until t + RC_OVERRIDE_TIME).

    Args:
        override_time: ``RC_OVERRIDE_TIME`` in s; 0 ignores overrides, negative never expires.
        receiver: whether an RC receiver is fitted (``SIM_RC_FAIL`` = 0).
    """

    __slots__ = ("_stamp", "_value", "override_time", "receiver")

    def __init__(self, override_time: float = 3.0, *, receiver: bool = False) -> None:
        self.override_time = override_time
        self.receiver = receiver
        self._value: list[int | None] = [None] * CHANNELS
        self._stamp: list[float] = [0.0] * CHANNELS

    def override(self, values: Sequence[int], now: float) -> None:
        """Apply RC_CHANNELS_OVERRIDE ``chan1_raw..`` with MAVLink's ignore/release semantics.

        ch1-8: 65535 = ignore, 0 = release. ch9 and up: 0 or 65535 = ignore, 65534 = release
        (the asymmetry is the MAVLink spec's); we keep only eight channels, like ArduSub's mixer.
        """
        if self.override_time == 0:
            return
        for i, v in enumerate(values[:CHANNELS]):
            if v == _IGNORE:
                continue
            if v == 0:
                if self.receiver:
                    self._value[i] = None  # back to the receiver's sticks
                # without one the last override stays until it expires (stamp unchanged)
            else:
                self._value[i] = int(v)
                self._stamp[i] = now

    def set_channels(self, values: Sequence[int | None], now: float) -> None:
        """Override the given channels (``None`` leaves one alone), e.g. from MANUAL_CONTROL."""
        if self.override_time == 0:
            return
        for i, v in enumerate(values[:CHANNELS]):
            if v is not None:
                self._value[i] = int(v)
                self._stamp[i] = now

    def clear(self) -> None:
        """Drop every override (failsafe: neutral controls)."""
        self._value = [None] * CHANNELS

    def channels(self, now: float) -> list[int]:
        """Channel values 1..8 at ``now`` after expiring stale overrides."""
        values = self._value
        timeout = self.override_time
        if timeout > 0:
            # expire first, then read: the same values as checking channel by channel
            stamps = self._stamp
            for i in range(CHANNELS):
                if values[i] is not None and now - stamps[i] > timeout:
                    values[i] = None
        return [NEUTRAL if v is None else v for v in values]

    @staticmethod
    def release_value(index: int) -> int:
        """The wire value that releases channel ``index`` (0-based)."""
        return 0 if index < CHANNELS else _RELEASE_HIGH
