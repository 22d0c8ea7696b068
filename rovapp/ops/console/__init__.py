"""The operator HTTP console (``[ops.console]``, docs/console.md): page, JSON API, SSE, BlueOS."""

from __future__ import annotations

from rovapp.ops.console.auth import ConsoleTokenError, load_token
from rovapp.ops.console.integrations import blueos_metadata, cockpit_extras
from rovapp.ops.console.server import ConsoleServer

__all__ = ["ConsoleServer", "ConsoleTokenError", "blueos_metadata", "cockpit_extras", "load_token"]
