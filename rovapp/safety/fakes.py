"""Test doubles for the supervisor's collaborators: a link, an output stage, a mission, a writer."""

from __future__ import annotations

from dataclasses import dataclass, field

from rovapp.messages import FusedCommand
from rovapp.vehicle.session import AutopilotState

__all__ = ["FakeLink", "FakeMission", "FakeOutput", "RecordingWriter"]


@dataclass
class FakeLink:
    """A link whose HEARTBEAT state the test sets."""

    link_up: bool = True
    autopilot: AutopilotState | None = None

    def beat(self, now: float, *, armed: bool, custom_mode: int = 2) -> None:
        """A HEARTBEAT at ``now`` (custom_mode 2 = ALT_HOLD, 19 = MANUAL)."""
        self.autopilot = AutopilotState(now, armed, custom_mode, 209 if armed else 81, 4)


@dataclass
class FakeOutput:
    """Counts ``safe_stop`` calls."""

    latched: bool = False
    stops: int = 0

    async def safe_stop(self) -> None:
        """Latch, as the real output stage does."""
        self.latched = True
        self.stops += 1


@dataclass
class FakeMission:
    """Records the hooks the supervisor calls."""

    finished: bool = False
    held: bool = False
    phase: str = "follow"  # a rovapp.mission.Phase value; "turn" for a corner
    aborted: bool = False
    calls: list[str] = field(default_factory=list)

    def hold(self, now: float) -> None:
        """Hold."""
        if not self.held:
            self.calls.append("hold")
        self.held = True

    def resume(self, now: float) -> None:
        """Resume."""
        if self.held:
            self.calls.append("resume")
        self.held = False

    def abort(self, now: float, reason: str) -> None:
        """Abort (once)."""
        if not self.aborted:
            self.calls.append(f"abort: {reason}")
        self.aborted = True


@dataclass
class RecordingWriter:
    """An output writer that keeps what it was asked to send."""

    sent: list[FusedCommand | str | None] = field(default_factory=list)

    async def write(self, cmd: FusedCommand) -> None:
        """Record ``cmd``."""
        self.sent.append(cmd)

    async def neutral(self) -> None:
        """Record neutral as ``None``."""
        self.sent.append(None)

    async def release(self) -> None:
        """Record a release as the string ``"release"``."""
        self.sent.append("release")
