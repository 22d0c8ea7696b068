"""Helpers shared by several sub-commands."""

from __future__ import annotations

import argparse
import os
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from rovapp.config_layers import ConfigSpec, LoadedLayers

__all__ = [
    "DEFAULT_CONFIG",
    "add_config_argument",
    "add_socket_arguments",
    "config_spec",
    "load_from_args",
]

#: Looked up when ``--config`` is not given: ``$ROVAPP_CONFIG``, then ``./config.toml``.
DEFAULT_CONFIG = "config.toml"

_LAYERS_HELP = (
    "; repeat it for overlays: later files override earlier ones, tables merged key by key, "
    "arrays (also [[arbiter.rules]]) replaced whole"
)


def add_config_argument(
    parser: argparse.ArgumentParser, *, positional: bool = False, default: bool = True
) -> None:
    """Add the config arguments every command that reads config takes.

    ``--config FILE`` (repeatable; or positional ``FILE...``), ``--config-dir DIR`` and
    ``--set KEY=VALUE`` (repeatable); see :mod:`rovapp.config_layers` for the merge order.
    With ``default`` False no file is read unless one is given (``rovapp sim``: defaults).
    """
    fallback = f"$ROVAPP_CONFIG or ./{DEFAULT_CONFIG}" if default else "none: the defaults"
    help_text = f"config file (default: {fallback}){_LAYERS_HELP}"
    if positional:
        parser.add_argument("files", nargs="*", metavar="FILE", help=help_text)
        # --config too, as every other command takes it: without it argparse would read
        # `--config FILE` as an abbreviation of --config-dir
        parser.add_argument(
            "--config",
            "-c",
            dest="more_files",
            action="append",
            default=[],
            metavar="FILE",
            help="a config file, as FILE (after the FILEs given without --config)",
        )
    else:
        parser.add_argument(
            "--config", "-c", dest="files", action="append", metavar="FILE", help=help_text
        )
    parser.add_argument(
        "--config-dir",
        type=Path,
        default=None,
        metavar="DIR",
        help="drop-in directory: its *.toml files are read in name order after the --config "
        "files (default: $ROVAPP_CONFIG_DIR; the service's is /etc/rovapp/config.d)",
    )
    parser.add_argument(
        "--set",
        dest="sets",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="set one value last, over every file (repeatable): KEY a dotted key path "
        '(app.log_level), VALUE a TOML value (10, true, [], "x"); anything that is not '
        "TOML is taken as a string (--set app.log_level=debug)",
    )
    parser.set_defaults(config_default=default)


def config_spec(args: argparse.Namespace) -> ConfigSpec:
    """The config layers the user asked for, with the defaults filled in."""
    from rovapp.config_layers import ConfigSpec

    given = [Path(f) for f in getattr(args, "files", None) or ()]
    given += [Path(f) for f in getattr(args, "more_files", None) or ()]
    if not given and getattr(args, "config_default", True):
        given = [Path(os.environ.get("ROVAPP_CONFIG") or DEFAULT_CONFIG)]
    directory = getattr(args, "config_dir", None)
    if directory is None and os.environ.get("ROVAPP_CONFIG_DIR"):
        directory = Path(os.environ["ROVAPP_CONFIG_DIR"])
    return ConfigSpec(tuple(given), tuple(getattr(args, "sets", None) or ()), directory)


def load_from_args(args: argparse.Namespace) -> LoadedLayers:
    """Read, merge and validate the config layers of ``args``.

    Raises:
        ConfigError: naming the file (or ``--set``) with the bad value, exit status 2.
    """
    from rovapp.config_layers import load_layered
    from rovapp.errors import ConfigError

    spec = config_spec(args)
    try:
        return load_layered(spec)
    except ConfigError as exc:
        if (
            exc.message == "file not found"
            and not getattr(args, "files", None)
            and not getattr(args, "more_files", None)
            and exc.file in {str(f) for f in spec.files}
        ):
            hint = "file not found (run from the repository, or pass --config)"
            raise ConfigError(exc.file, hint) from None
        raise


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
