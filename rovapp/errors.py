"""The small exception hierarchy of rovapp; every error carries the context a user needs."""

from __future__ import annotations

__all__ = ["ConfigError", "PluginError", "RovappError", "UsageError"]


class RovappError(Exception):
    """Base of every error rovapp raises on purpose."""

    #: Process exit status the CLI uses for this error.
    exit_code: int = 1


class UsageError(RovappError):
    """The user asked for something that cannot be done as asked (exit status 2)."""

    exit_code = 2


class ConfigError(UsageError):
    """A configuration file is missing, unreadable or invalid (exit status 2).

    Args:
        file: the file the problem is in.
        message: one line naming the key path, the bad value and what is allowed.
    """

    def __init__(self, file: str, message: str) -> None:
        super().__init__(f"{file}: {message}")
        self.file = file
        self.message = message


class PluginError(UsageError):
    """A plugin cannot be loaded: duplicate name, wrong protocol or bad config model."""

    def __init__(self, plugin: str, message: str) -> None:
        super().__init__(f"plugin {plugin!r}: {message}")
        self.plugin = plugin
