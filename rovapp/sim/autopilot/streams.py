"""Telemetry scheduling: default intervals, SET_MESSAGE_INTERVAL and REQUEST_DATA_STREAM."""

from __future__ import annotations

from rovapp.sim.autopilot.constants import DEFAULT_INTERVALS, STREAM_GROUPS

__all__ = ["StreamScheduler"]

_HEARTBEAT = 0
_ALL_STREAMS = 0


class StreamScheduler:
    """Which message is due when; intervals in seconds, ``None`` = not streamed.

    Args:
        defaults: message id → default interval (s); the contract's rates unless given.
    """

    def __init__(self, defaults: dict[int, float] | None = None) -> None:
        self._defaults = dict(DEFAULT_INTERVALS if defaults is None else defaults)
        self._interval: dict[int, float | None] = dict(self._defaults)
        self._due: dict[int, float] = {}
        # earliest due time over all streams: ticks between sends return at once
        self._earliest = float("-inf")

    def streamable(self, msg_id: int) -> bool:
        """Whether this emulator can stream ``msg_id`` at all."""
        return msg_id in self._defaults

    def interval(self, msg_id: int) -> float | None:
        """Current interval of ``msg_id`` in s (``None`` when it is not streamed)."""
        return self._interval.get(msg_id)

    def set_interval(self, msg_id: int, interval_us: float, now: float) -> bool:
        """MAV_CMD_SET_MESSAGE_INTERVAL: -1 stops, 0 restores the default, >0 sets µs.

        Returns:
            False when the message cannot be streamed (the command then FAILS, as ArduPilot's).
        """
        if not self.streamable(msg_id):
            return False
        if interval_us < 0:
            self._interval[msg_id] = None
        elif interval_us == 0:
            self._interval[msg_id] = self._defaults[msg_id]
        else:
            self._interval[msg_id] = interval_us / 1e6
        self._due[msg_id] = now  # takes effect at once (contract: "within 1 s")
        self._earliest = min(self._earliest, now)
        return True

    def request_data_stream(self, stream_id: int, rate_hz: int, start: bool, now: float) -> None:
        """REQUEST_DATA_STREAM: set a group's rate; it overrides earlier SET_MESSAGE_INTERVALs.

        ``MAV_DATA_STREAM_ALL`` sets every streamed message except HEARTBEAT (contract §2b).
        """
        if stream_id == _ALL_STREAMS:
            ids = [m for m in self._defaults if m != _HEARTBEAT]
        else:
            ids = list(STREAM_GROUPS.get(stream_id, ()))
        for msg_id in ids:
            self._interval[msg_id] = 1.0 / rate_hz if start and rate_hz > 0 else None
            self._due[msg_id] = now
        self._earliest = min(self._earliest, now)

    def due(self, now: float) -> list[int]:
        """Ids due at ``now`` (in id order); each one's next time is scheduled."""
        if now + 1e-9 < self._earliest:
            return []
        out: list[int] = []
        earliest = float("inf")
        for msg_id, interval in self._interval.items():
            if interval is None:
                continue
            due = self._due.get(msg_id, now)
            if now + 1e-9 >= due:
                out.append(msg_id)
                nxt = due + interval
                # after a stall, restart the phase rather than sending a burst
                due = self._due[msg_id] = nxt if nxt > now else now + interval
            earliest = min(earliest, due)
        self._earliest = earliest
        return sorted(out)
