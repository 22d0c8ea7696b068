"""What the command handler needs of the autopilot it answers for (the emulator provides it).

:class:`~rovapp.sim.autopilot.commands.CommandHandler` is built by and acts on
:class:`~rovapp.sim.autopilot.emulator.ArduSubEmulator`; typing it against this protocol
instead of the emulator class keeps the two modules from importing each other.
"""

from __future__ import annotations

from typing import Any, Protocol

from rovapp.sim.autopilot.params import ParamTable
from rovapp.sim.autopilot.streams import StreamScheduler
from rovapp.sim.autopilot.telemetry import TelemetryContext
from rovapp.sim.endpoints_config import AutopilotSettings

__all__ = ["CommandHost"]


class CommandHost(Protocol):
    """The autopilot state and actions a command may read or change."""

    settings: AutopilotSettings
    params: ParamTable
    streams: StreamScheduler
    armed: bool

    def send(self, msg: Any) -> None:
        """Queue one message from the autopilot."""
        ...

    def statustext(self, severity: int, text: str) -> None:
        """Queue a STATUSTEXT (``MAV_SEVERITY_*``)."""
        ...

    def booted(self, now: float) -> bool:
        """Whether start-up is over (arming is refused before)."""
        ...

    def arm(self, now: float) -> None:
        """Arm (the handler has done the checks)."""
        ...

    def disarm(self) -> None:
        """Disarm."""
        ...

    def set_mode(self, mode: int, *, announce: bool = False) -> None:
        """Switch to a validated mode."""
        ...

    def context(self, now: float) -> TelemetryContext:
        """Everything the telemetry reports at ``now`` (for a requested message)."""
        ...
