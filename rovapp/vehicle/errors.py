"""Errors of the vehicle link; each carries what an operator needs to act on it."""

from __future__ import annotations

from rovapp.errors import RovappError

__all__ = [
    "CommandRejectedError",
    "CommandTimeoutError",
    "LinkOpenError",
    "VehicleError",
    "VehicleLinkLostError",
]


class VehicleError(RovappError):
    """Base of the vehicle link's errors."""


class CommandTimeoutError(VehicleError):
    """No COMMAND_ACK (or no confirming HEARTBEAT) arrived in time, after every retry."""

    def __init__(self, what: str, waited_s: float, attempts: int) -> None:
        super().__init__(f"{what}: no answer after {attempts} attempt(s), {waited_s:.2f} s each")
        self.what = what
        self.attempts = attempts


class CommandRejectedError(VehicleError):
    """The autopilot answered with a result other than ACCEPTED.

    Attributes:
        result: the MAV_RESULT code (ArduSub: 2 DENIED, 3 UNSUPPORTED, 4 FAILED).
        statustext: STATUSTEXT lines the autopilot sent since the command (its reason).
    """

    def __init__(self, what: str, result: int, result_name: str, statustext: list[str]) -> None:
        reason = f" ({'; '.join(statustext)})" if statustext else ""
        super().__init__(f"{what}: {result} {result_name}{reason}")
        self.what = what
        self.result = result
        self.statustext = statustext


class VehicleLinkLostError(VehicleError):
    """The autopilot's HEARTBEAT stopped; the output stage went neutral and tried to disarm."""


class LinkOpenError(VehicleError):
    """The connection's socket, port or device cannot be opened (in use, missing, no access)."""

    def __init__(self, connection: str, exc: OSError) -> None:
        super().__init__(f"[vehicle] connection {connection!r}: cannot open: {exc.strerror or exc}")
        self.connection = connection
        self.errno = exc.errno
