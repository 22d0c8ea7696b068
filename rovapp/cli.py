"""The ``rovapp`` command line: one sub-command per module in :mod:`rovapp.commands`.

Exit codes: 0 ok, 1 runtime failure, 2 usage or configuration error. Errors rovapp raises on
purpose (:class:`~rovapp.errors.RovappError`) are printed as one message, never as a traceback.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from rovapp import __version__
from rovapp.errors import RovappError

__all__ = ["COMMANDS", "build_parser", "main"]

#: Sub-command modules, in the order ``--help`` lists them.
COMMANDS: tuple[str, ...] = (
    "demo",
    "sweep",
    "tune",
    "run",
    "sim",
    "probe",
    "status",
    "mission",
    "dataset",
    "train",
    "report",
    "replay",
    "config",
    "plugins",
    "install-service",
    "bench",
)


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # type: ignore[override]
        # argparse exits 2 on usage errors already; keep that, with our prefix.
        self.print_usage(sys.stderr)
        self.exit(2, f"rovapp: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    """The full parser with every sub-command registered."""
    parser = _Parser(
        prog="rovapp",
        description=(
            "BlueROV2 autonomy: FIT2-FELM sonar contour classification inside a hierarchical "
            "fuzzy wall-following strategy."
        ),
    )
    parser.add_argument("--version", action="version", version=f"rovapp {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for name in COMMANDS:
        module = importlib.import_module(f"rovapp.commands.{name.replace('-', '_')}")
        module.register(sub)
    return parser


#: Import names of optional dependencies → the extra that installs them.
OPTIONAL_MODULES = {
    "sklearn": "train",
    "matplotlib": "train",
    "pyit2fls": "train",
    "distributed": "sweep",
    "dask": "sweep",
    "optuna": "sweep",
    "rich": "sweep",
    "tomli_w": "sweep",
}


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``rovapp`` console script; returns the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    handler = getattr(args, "handler", None)
    if handler is None:
        parser.print_help(sys.stderr)
        return 2
    try:
        status: int = handler(args)
    except RovappError as exc:
        print(f"rovapp: error: {exc}", file=sys.stderr)
        return exc.exit_code
    except ModuleNotFoundError as exc:
        extra = OPTIONAL_MODULES.get((exc.name or "").partition(".")[0])
        if extra is None:
            raise
        # Training, reports and figures are desk work: the vehicle's install leaves them out.
        print(
            f"rovapp: error: {args.command} needs {exc.name!r}, which is not installed: "
            f"pip install 'rovapp[{extra}]'",
            file=sys.stderr,
        )
        return 2
    except KeyboardInterrupt:
        return 130
    return status


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
