"""The ``[ops]`` config section: status socket, MCAP recording, Foxglove live view, HTTP console.

Kept in its own module (and on its own strict base, identical to ``rovapp.config.StrictModel``)
so that ``rovapp.config`` can include it without an import cycle.
"""

from __future__ import annotations

import ipaddress
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

__all__ = [
    "ConsoleConfig",
    "LiveConfig",
    "OpsConfig",
    "RecordingConfig",
    "StatusConfig",
    "is_loopback_host",
]


class _Strict(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid", validate_default=True)


class StatusConfig(_Strict):
    """``[ops.status]``: the unix socket ``rovapp status`` asks."""

    enabled: bool = True
    socket: str = Field(
        "",
        description="socket path; empty: $RUNTIME_DIRECTORY/status.sock (systemd), else "
        "$XDG_RUNTIME_DIR/rovapp/status.sock, else /tmp/rovapp-$UID/status.sock",
    )
    status_period_s: float = Field(
        10.0, gt=0, le=3600, description="how often the one-line STATUS= shown by systemctl is sent"
    )


class RecordingConfig(_Strict):
    """``[ops.recording]``: bus topics to MCAP files, rotated, written off the event loop."""

    enabled: bool = False
    directory: str = Field(
        "", description="empty: $STATE_DIRECTORY/recordings (systemd), else ./recordings"
    )
    topics: list[str] = Field(
        default_factory=lambda: ["*"], description="topic names or shell-style patterns"
    )
    buffer: int = Field(4096, ge=16, le=1_000_000, description="messages queued for the writer")
    segment_mb: float = Field(64.0, gt=0, le=4096, description="rotate after this many MiB")
    segment_s: float = Field(600.0, gt=0, le=86_400, description="rotate after this much time")
    keep_mb: float = Field(
        2048.0, gt=0, description="delete the oldest finished segments beyond this total"
    )
    compression: Literal["zstd", "lz4", "none"] = "zstd"


class LiveConfig(_Strict):
    """``[ops.live]``: a Foxglove WebSocket server for a live view (off by default)."""

    enabled: bool = False
    host: str = Field("127.0.0.1", min_length=1, description="address to bind; 0.0.0.0 = all")
    port: int = Field(8765, ge=0, le=65535, description="0 picks a free port")
    topics: list[str] = Field(
        default_factory=lambda: [
            "vehicle.status",
            "vehicle.attitude",
            "sensors.*",
            "behaviours.*",
            "arbiter.*",
            "mission.*",
        ],
        description="topic names or shell-style patterns",
    )


def is_loopback_host(host: str) -> bool:
    """True for ``localhost`` and any address in 127.0.0.0/8 or ``::1`` (a name is not resolved)."""
    if host.lower() in {"localhost", "localhost."}:
        return True
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        return False


class ConsoleConfig(_Strict):
    """``[ops.console]``: the operator HTTP console (``rovapp.ops.console``, docs/console.md).

    Mission commands need ``Authorization: Bearer <token>`` when ``token_file`` is set. Without
    one the console must listen on loopback, and commands are then taken only from loopback
    clients with a loopback ``Host`` and a same-origin (or no) ``Origin``: another web page open
    in the operator's browser cannot post them.
    """

    enabled: bool = True
    host: str = Field(
        "127.0.0.1",
        min_length=1,
        description="address to bind; not loopback (e.g. 0.0.0.0, the tether's address): "
        "token_file is required",
    )
    port: int = Field(
        8089, ge=0, le=65535, description="0 picks a free port (BlueOS' ttyd terminal has 8088)"
    )
    token_file: str = Field(
        "",
        description="file holding the bearer token for mission commands (owner-only: mode 0600 "
        "or stricter; read at start); empty: no token, loopback only",
    )

    @model_validator(mode="after")
    def _token_off_loopback(self) -> ConsoleConfig:
        if not self.token_file and not is_loopback_host(self.host):
            msg = (
                f"host = {self.host!r} is not a loopback address (127.0.0.0/8, ::1, localhost) "
                "and token_file is empty: a console reachable from the network must require a "
                "token; set token_file (a file made with install -m 600) or bind 127.0.0.1"
            )
            raise ValueError(msg)
        return self


class OpsConfig(_Strict):
    """``[ops]``: everything that serves operators rather than the control loop."""

    status: StatusConfig = StatusConfig()
    recording: RecordingConfig = RecordingConfig()
    live: LiveConfig = LiveConfig()
    console: ConsoleConfig = ConsoleConfig()
