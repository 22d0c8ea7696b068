"""Helpers shared by several sub-commands."""

from __future__ import annotations

import argparse
import os
from pathlib import Path

__all__ = ["DEFAULT_CONFIG", "add_config_argument", "config_path"]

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
