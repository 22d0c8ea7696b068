"""structlog, configured once at start.

Human console output on a terminal, JSON lines for journald, files and pipes
(:func:`choose_format`). The level comes
from config, overridden by ``ROVAPP_LOG_LEVEL``. Filtered-out levels cost nothing (structlog's
filtering bound logger), which matters on a Raspberry Pi's control loop.
"""

from __future__ import annotations

import logging
import os
import sys
from collections.abc import Mapping
from typing import Any, Literal, TextIO

import structlog

__all__ = ["LEVELS", "choose_format", "configure_logging", "get_logger", "resolve_level"]

LEVELS: dict[str, int] = {
    "debug": logging.DEBUG,
    "info": logging.INFO,
    "warning": logging.WARNING,
    "error": logging.ERROR,
}


def resolve_level(configured: str) -> str:
    """The effective level name: ``ROVAPP_LOG_LEVEL`` if set and valid, else ``configured``."""
    env = os.environ.get("ROVAPP_LOG_LEVEL", "").strip().lower()
    return env if env in LEVELS else configured


def _is_journal(stream: TextIO, environ: Mapping[str, str]) -> bool:
    """Whether ``stream`` is systemd's journal stream (``JOURNAL_STREAM`` = its device:inode).

    systemd sets ``JOURNAL_STREAM`` for a unit whose output goes to the journal; a shell
    started from such a unit inherits it, so only a matching file counts (systemd.exec(5)).
    """
    dev, _, ino = environ.get("JOURNAL_STREAM", "").partition(":")
    try:
        st = os.fstat(stream.fileno())
        return (st.st_dev, st.st_ino) == (int(dev), int(ino))
    except (OSError, ValueError, AttributeError):  # no env, no file descriptor (StringIO)
        return False


def choose_format(
    fmt: Literal["auto", "console", "json"],
    stream: TextIO,
    environ: Mapping[str, str] | None = None,
) -> Literal["console", "json"]:
    """The format ``auto`` stands for on ``stream``; ``console`` and ``json`` as given.

    journald (``JOURNAL_STREAM`` names the stream): JSON lines, fields it keeps. A terminal:
    console lines a person reads. Anything else (a pipe, a file): JSON lines for the machine.
    """
    if fmt != "auto":
        return fmt
    if _is_journal(stream, os.environ if environ is None else environ):
        return "json"
    try:
        return "console" if stream.isatty() else "json"
    except ValueError:  # a closed stream
        return "json"


def configure_logging(
    level: str = "info",
    fmt: Literal["auto", "console", "json"] = "auto",
    stream: TextIO | None = None,
    *,
    cache: bool = True,
) -> None:
    """Configure structlog for the whole process (call once, in ``main``).

    Args:
        level: minimum level name (see :data:`LEVELS`); ``ROVAPP_LOG_LEVEL`` wins over it.
        fmt: ``console`` (coloured key=value), ``json`` (one object per line) or ``auto``
            (:func:`choose_format`).
        stream: where to write; default standard error, so standard output stays for results.
        cache: cache loggers on first use (off in tests, which reconfigure).
    """
    out = stream if stream is not None else sys.stderr
    renderer: Any
    if choose_format(fmt, out) == "console":
        renderer = structlog.dev.ConsoleRenderer(colors=out.isatty())
    else:
        renderer = structlog.processors.JSONRenderer(sort_keys=False)
    structlog.configure(
        processors=[
            structlog.contextvars.merge_contextvars,
            structlog.processors.add_log_level,
            structlog.processors.TimeStamper(fmt="iso", utc=True),
            structlog.processors.StackInfoRenderer(),
            structlog.processors.format_exc_info,
            renderer,
        ],
        wrapper_class=structlog.make_filtering_bound_logger(LEVELS[resolve_level(level)]),
        logger_factory=structlog.PrintLoggerFactory(out),
        cache_logger_on_first_use=cache,
    )


def get_logger(component: str, **context: Any) -> Any:
    """A logger bound with ``component`` and any extra context."""
    return structlog.get_logger().bind(component=component, **context)
