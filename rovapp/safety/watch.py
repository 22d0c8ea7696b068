"""Pure detectors of the supervisor: per-sensor health from bus readings, leak from SYS_STATUS.

No clock and no bus here: the supervisor feeds readings with their stamps and asks at a time,
so every rule can be tested with plain numbers.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

from rovapp.safety.config import SensorWatchConfig

__all__ = ["LEAK_BIT", "RebootWatch", "SensorWatch", "leak_reported", "reading_value"]

#: ``MAV_SYS_STATUS_SENSOR_LEAK`` of the ``*_extended`` SYS_STATUS fields (rov-domain.md §1.9).
LEAK_BIT = 2


def reading_value(value: object) -> tuple[float, ...]:
    """A reading as a tuple of floats (a sonar scan has several, other sensors one)."""
    if isinstance(value, tuple):
        return tuple(float(v) for v in value)
    return (float(value),)  # type: ignore[arg-type]


class SensorWatch:
    """Health of one sensor topic: stale (silent), invalid (NaN, out of range) or stuck.

    A sonar range may be NaN (no echo at that angle); a scan counts as invalid only if one of
    its finite ranges is out of range, or every range is NaN while the config demands a value.

    Args:
        name: the sensor's name in events.
        config: thresholds.
        start: time from which silence is counted (the supervisor's start).
        nan_allowed: NaN entries are legal (sonar).
    """

    def __init__(
        self, name: str, config: SensorWatchConfig, start: float, *, nan_allowed: bool = False
    ) -> None:
        self.name = name
        self.config = config
        self.nan_allowed = nan_allowed
        self.last_good = start  # last sign of life: a valid reading, or a rejected reply
        self.last_valid = start  # last valid reading
        self.last_change = start
        self.last_value: tuple[float, ...] | None = None
        self.last_invalid: str = ""
        self.invalid = 0
        self.readings = 0

    def _problem(self, values: tuple[float, ...]) -> str:
        c = self.config
        finite = [v for v in values if not math.isnan(v)]
        if len(finite) < len(values) and not self.nan_allowed:
            return "NaN reading"
        if any(math.isinf(v) or v < c.min_value or v > c.max_value for v in finite):
            return f"out of range [{c.min_value}, {c.max_value}]: {finite}"
        return ""

    def offer(self, value: object, stamp: float) -> None:
        """Take one reading published at ``stamp``."""
        self.readings += 1
        values = reading_value(value)
        problem = self._problem(values)
        if problem:
            self.invalid += 1
            self.last_invalid = problem
            return
        self.last_invalid = ""
        self.last_good = max(self.last_good, stamp)
        self.last_valid = stamp
        # NaN != NaN: compare representations so an all-NaN sonar scan can still be "stuck".
        if self.last_value is None or repr(values) != repr(self.last_value):
            self.last_change = stamp
            self.last_value = values

    def alive(self, stamp: float) -> None:
        """The device answered at ``stamp`` but its reading was rejected by the driver.

        An echosounder that sees no wall replies with confidence 0 (rejected, never published):
        that is a working device in open water, not a silent one.
        """
        self.last_good = max(self.last_good, stamp)
        self.last_invalid = ""

    def fault(self, now: float) -> tuple[str, str] | None:
        """``(kind, detail)`` of the current fault, or ``None`` when healthy."""
        c = self.config
        silent = now - self.last_good
        if silent > c.stale_s:
            if self.last_invalid:
                return "sensor_invalid", f"{self.last_invalid} for {silent:.1f} s"
            return "sensor_stale", f"no valid reading for {silent:.1f} s"
        fresh = now - self.last_valid <= c.stale_s  # stuck needs readings that keep coming
        if c.stuck_s > 0 and fresh and now - self.last_change > c.stuck_s:
            return "sensor_stuck", f"identical readings for {now - self.last_change:.1f} s"
        return None


def leak_reported(fields: Mapping[str, float]) -> bool:
    """Whether a SYS_STATUS reports a leak: leak sensor enabled and not healthy (ArduSub 4.x)."""
    enabled = int(fields.get("onboard_control_sensors_enabled_extended", 0))
    health = int(fields.get("onboard_control_sensors_health_extended", 0))
    return bool(enabled & LEAK_BIT) and not health & LEAK_BIT


class RebootWatch:
    """Tells an autopilot reboot from a pilot's disarm or mode change.

    A rebooted ArduSub comes back disarmed in MANUAL, like a vehicle the pilot disarmed and
    switched; what differs is the way there: the reboot silences the HEARTBEAT for a while
    (the 1 Hz beat leaves a gap of at least ``gap_s``) and restarts the autopilot's boot clock
    (``time_boot_ms`` of ATTITUDE falls). Either sign, until a HEARTBEAT *after* it shows the
    vehicle as rovapp left it (:meth:`clear`), makes :attr:`rebooted` true.

    Args:
        gap_s: a HEARTBEAT gap at least this long counts as a reboot (``[app.takeover]
            reboot_gap_s``).
    """

    def __init__(self, gap_s: float) -> None:
        self.gap_s = gap_s
        self._beat: float | None = None
        self._boot_ms: float | None = None
        self._sign_at = -math.inf
        #: What was seen, or empty: ``"heartbeat gap 2.0 s"``, ``"boot time went back"``.
        self.sign = ""

    @property
    def rebooted(self) -> bool:
        """True once a reboot sign was seen and not cleared since."""
        return bool(self.sign)

    def clear(self, stamp: float = math.inf) -> None:
        """Forget the signs up to ``stamp`` (default: all).

        Called when a HEARTBEAT stamped ``stamp`` shows the vehicle as rovapp left it: earlier
        signs explained nothing.
        """
        if self._sign_at <= stamp:
            self.sign = ""

    def _seen(self, sign: str, stamp: float) -> None:
        self.sign, self._sign_at = sign, stamp

    def heartbeat(self, stamp: float) -> None:
        """Offer the stamp of the latest autopilot HEARTBEAT (repeats are ignored)."""
        last = self._beat
        if last is not None and stamp > last and stamp - last >= self.gap_s:
            self._seen(f"heartbeat gap {stamp - last:.1f} s", stamp)
        if last is None or stamp > last:
            self._beat = stamp

    def boot_time(self, time_boot_ms: float, stamp: float) -> None:
        """Offer the autopilot's boot clock (ATTITUDE ``time_boot_ms``) received at ``stamp``."""
        last = self._boot_ms
        if last is not None and time_boot_ms + 1000.0 < last:
            self._seen("boot time went back", stamp)
        self._boot_ms = time_boot_ms
