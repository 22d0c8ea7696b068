"""What the failsafe supervisor needs of the link, the output stage and the mission.

Protocols only, so :mod:`rovapp.safety.supervisor` is tested with the fakes of
:mod:`rovapp.safety.fakes` and never imports the vehicle stack or the mission.
"""

from __future__ import annotations

from typing import Protocol

from rovapp.vehicle.session import AutopilotState

__all__ = ["MissionControl", "SupervisedLink", "SupervisedOutput"]


class SupervisedLink(Protocol):
    """What the supervisor reads from the vehicle link."""

    @property
    def link_up(self) -> bool:
        """True while the autopilot HEARTBEAT is fresh."""
        ...

    @property
    def autopilot(self) -> AutopilotState | None:
        """The last autopilot HEARTBEAT."""
        ...


class SupervisedOutput(Protocol):
    """What the supervisor needs from the output stage."""

    @property
    def latched(self) -> bool:
        """True once ``safe_stop`` ran (we disarmed on purpose)."""
        ...

    async def safe_stop(self) -> None:
        """Latch neutral and disarm."""
        ...


class MissionControl(Protocol):
    """The mission's failsafe hooks (:class:`rovapp.mission.Mission`)."""

    @property
    def finished(self) -> bool:
        """True once the mission ended."""
        ...

    def hold(self, now: float) -> None:
        """Stop advancing."""
        ...

    def resume(self, now: float) -> None:
        """Continue after a hold."""
        ...

    def abort(self, now: float, reason: str) -> None:
        """Abort: surface and finish."""
        ...
