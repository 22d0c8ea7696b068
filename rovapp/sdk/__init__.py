"""The public plugin SDK: everything a behaviour plugin imports, from one place.

* :class:`Behaviour` — the base class (lifecycle, fresh inputs, telemetry, the arbiter's
  ``error``); a plugin implements ``compute(now)``;
* :class:`TelemetryReader`, :data:`TELEMETRY_FIELDS` — autopilot messages by name, fresh by
  their own stamp, fields in SI;
* the message types and topics (:mod:`rovapp.messages`), the context and lifecycle
  (:mod:`rovapp.plugins`), :class:`StrictModel` for the Config model, :func:`next_tick`;
* for tests: :mod:`rovapp.testing` (``BehaviourHarness``, ``run_closed_loop``).

The package is typed (``py.typed``): ``mypy --strict`` finds these types from any folder once
rovapp is installed in the environment.
"""

from __future__ import annotations

from rovapp.bus import Bus, LatestValue, Topic
from rovapp.clock import Clock, next_tick
from rovapp.messages import (
    BehaviourCommand,
    DepthReading,
    Dof,
    HeadingReading,
    MavlinkTelemetry,
    RangeReading,
    Topics,
)
from rovapp.models import StrictModel
from rovapp.plugins import Lifecycle, PluginContext
from rovapp.sdk.behaviour import Behaviour
from rovapp.sdk.telemetry import (
    TELEMETRY_FIELDS,
    TelemetryField,
    TelemetryReader,
    UnknownFieldError,
)

__all__ = [
    "TELEMETRY_FIELDS",
    "Behaviour",
    "BehaviourCommand",
    "Bus",
    "Clock",
    "DepthReading",
    "Dof",
    "HeadingReading",
    "LatestValue",
    "Lifecycle",
    "MavlinkTelemetry",
    "PluginContext",
    "RangeReading",
    "StrictModel",
    "TelemetryField",
    "TelemetryReader",
    "Topic",
    "Topics",
    "UnknownFieldError",
    "next_tick",
]
