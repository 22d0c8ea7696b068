"""Reading autopilot telemetry in a plugin: one message by name, fresh by its own stamp, in SI.

The vehicle link decodes the autopilot's messages once and publishes each on
``Topics.TELEMETRY`` as a :class:`~rovapp.messages.MavlinkTelemetry`: the message name and
its numeric fields by their MAVLink names, arrays as ``name[i]`` (``voltages[0]``), in
MAVLink's units (mV, cA, hPa, ...). Every message shares that one topic, so the topic's age
says nothing about one message (ATTITUDE at 25 Hz keeps it fresh while SYS_STATUS is gone):
:class:`TelemetryReader` keeps only its message (``accept=``) and judges freshness by that
message's stamp.

:data:`TELEMETRY_FIELDS` lists the fields a behaviour most often needs with their unit, their
scale to SI and the value MAVLink uses for "not known"; :meth:`TelemetryReader.value` returns
them converted, or ``None`` when stale, missing or unknown. Other fields are read raw with
:meth:`TelemetryReader.raw`.
"""

from __future__ import annotations

from dataclasses import dataclass

from rovapp.bus import Bus, LatestValue
from rovapp.messages import MavlinkTelemetry, Topics

__all__ = ["TELEMETRY_FIELDS", "TelemetryField", "TelemetryReader", "UnknownFieldError"]


@dataclass(frozen=True, slots=True)
class TelemetryField:
    """One field of an autopilot message: its SI unit, scale and "not known" values."""

    unit: str
    scale: float
    missing: tuple[float, ...]
    description: str

    def convert(self, raw: float) -> float | None:
        """``raw`` in SI (``raw * scale``), or ``None`` when it is a "not known" value."""
        return None if raw in self.missing else raw * self.scale


_U16 = 65535.0  # UINT16_MAX
#: (message, field) -> what it is. Units are SI after the scale, except % and degrees.
TELEMETRY_FIELDS: dict[tuple[str, str], TelemetryField] = {
    ("SYS_STATUS", "voltage_battery"): TelemetryField("V", 1e-3, (_U16,), "battery voltage"),
    ("SYS_STATUS", "current_battery"): TelemetryField(
        "A", 1e-2, (-1.0,), "battery current (-1: no current sensor)"
    ),
    ("SYS_STATUS", "battery_remaining"): TelemetryField(
        "%", 1.0, (-1.0,), "charge left, from the charge drawn against BATT_CAPACITY"
    ),
    ("BATTERY_STATUS", "voltages[0]"): TelemetryField(
        "V", 1e-3, (_U16,), "the pack's voltage without cell monitoring, else cell 1"
    ),
    ("BATTERY_STATUS", "current_battery"): TelemetryField("A", 1e-2, (-1.0,), "battery current"),
    ("BATTERY_STATUS", "current_consumed"): TelemetryField("Ah", 1e-3, (-1.0,), "charge drawn"),
    ("BATTERY_STATUS", "energy_consumed"): TelemetryField("J", 100.0, (-1.0,), "energy drawn"),
    ("BATTERY_STATUS", "battery_remaining"): TelemetryField("%", 1.0, (-1.0,), "charge left"),
    ("SCALED_PRESSURE2", "press_abs"): TelemetryField("Pa", 100.0, (), "Bar30 absolute pressure"),
    ("SCALED_PRESSURE2", "temperature"): TelemetryField("degC", 1e-2, (), "Bar30 temperature"),
    ("VFR_HUD", "alt"): TelemetryField("m", 1.0, (), "altitude: minus the depth on ArduSub"),
    ("VFR_HUD", "heading"): TelemetryField("deg", 1.0, (), "heading, 0..359"),
    ("VFR_HUD", "climb"): TelemetryField("m/s", 1.0, (), "climb rate (up +)"),
    ("ATTITUDE", "roll"): TelemetryField("rad", 1.0, (), "roll"),
    ("ATTITUDE", "pitch"): TelemetryField("rad", 1.0, (), "pitch"),
    ("ATTITUDE", "yaw"): TelemetryField("rad", 1.0, (), "yaw"),
    ("GLOBAL_POSITION_INT", "relative_alt"): TelemetryField("m", 1e-3, (), "altitude (- depth)"),
}


class UnknownFieldError(KeyError):
    """:meth:`TelemetryReader.value` of a field :data:`TELEMETRY_FIELDS` does not list."""


class TelemetryReader:
    """The newest message ``message`` from the autopilot, and its fields in SI.

    Args:
        bus: the app's bus.
        reader: the subscriber's name in the bus statistics (e.g. ``behaviours.surface``).
        message: the MAVLink message name.
    """

    def __init__(self, bus: Bus, reader: str, message: str) -> None:
        self.message = message
        self._sub: LatestValue[MavlinkTelemetry] = bus.latest(
            Topics.TELEMETRY, reader, accept=lambda m: m.name == message
        )

    def latest(self) -> MavlinkTelemetry | None:
        """The newest such message, however old."""
        return self._sub.peek()

    def fresh(self, now: float, max_age_s: float) -> MavlinkTelemetry | None:
        """The newest such message if it was received within ``max_age_s`` of ``now``."""
        message = self._sub.peek()
        if message is None or now - message.stamp > max_age_s:
            return None
        return message

    def raw(self, field: str, now: float, max_age_s: float) -> float | None:
        """A field as the autopilot sent it (MAVLink units), or ``None`` if stale or absent."""
        message = self.fresh(now, max_age_s)
        return None if message is None else message.fields.get(field)

    def value(self, field: str, now: float, max_age_s: float) -> float | None:
        """A :data:`TELEMETRY_FIELDS` field in SI, or ``None`` if stale, absent or "not known".

        Raises:
            UnknownFieldError: the field is not in :data:`TELEMETRY_FIELDS` (use :meth:`raw`).
        """
        spec = TELEMETRY_FIELDS.get((self.message, field))
        if spec is None:
            known = sorted(f for m, f in TELEMETRY_FIELDS if m == self.message)
            raise UnknownFieldError(
                f"{self.message}.{field} has no unit in TELEMETRY_FIELDS (listed: "
                f"{', '.join(known) or 'none'}); read it with raw()"
            )
        raw = self.raw(field, now, max_age_s)
        return None if raw is None else spec.convert(raw)

    def close(self) -> None:
        """Unsubscribe."""
        self._sub.close()
