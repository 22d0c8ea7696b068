"""Helpers shared by several sub-commands."""

from __future__ import annotations

import argparse
import os
from pathlib import Path

__all__ = ["DEFAULT_CONFIG", "add_config_argument", "add_socket_arguments", "config_path"]

#: Looked up when ``--config`` is not given: ``$ROVAPP_CONFIG``, then ``./config.toml``.
DEFAULT_CONFIG = "config.toml"


def add_config_argument(parser: argparse.ArgumentParser, *, positional: bool = False) -> None:
    """Add the config-file argument every command that reads config takes."""
    help_text = f"config file (default: $ROVAPP_CONFIG or ./{DEFAULT_CONFIG})"
    if positional:
        parser.add_argument("file", nargs="?", default=None, metavar="FILE", help=help_text)
    else:
        parser.add_argument(
            "--config", "-c", dest="file", default=None, metavar="FILE", help=help_text
        )


def config_path(args: argparse.Namespace) -> Path:
    """The config file the user asked for, resolved against the defaults."""
    given = getattr(args, "file", None)
    return Path(given or os.environ.get("ROVAPP_CONFIG") or DEFAULT_CONFIG)


def add_socket_arguments(parser: argparse.ArgumentParser, *, timeout_s: float, why: str) -> None:
    """``--socket``, ``--json`` and ``--timeout`` of the commands that ask the running service."""
    parser.add_argument(
        "--socket",
        type=Path,
        default=None,
        metavar="PATH",
        help="status socket (default: /run/rovapp/status.sock, then the per-user fallbacks)",
    )
    parser.add_argument("--json", action="store_true", help="print the raw JSON answer")
    parser.add_argument(
        "--timeout",
        type=float,
        default=timeout_s,
        metavar="S",
        help=f"give up after S seconds{why} (default {timeout_s:g})",
    )
