"""``rovapp install-service``: install or upgrade the systemd service on the vehicle."""

from __future__ import annotations

import argparse
import shlex
import sys
from collections.abc import Sequence
from pathlib import Path

__all__ = ["main", "register", "run"]


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the ``install-service`` command."""
    parser = sub.add_parser(
        "install-service",
        help="install or upgrade rovapp as a systemd service (run with sudo on the Pi)",
        description="Create the rovapp user and groups, a venv under /opt/rovapp with rovapp "
        "installed, /etc/rovapp/config.toml if absent (an existing config is never replaced), "
        "and the systemd unit, enabled. Idempotent: a second run changes nothing; after a "
        "`git pull` it upgrades the venv and unit and restarts the service.",
    )
    parser.add_argument(
        "--source",
        type=Path,
        default=None,
        metavar="DIR",
        help="rovapp checkout to install from (default: the one this rovapp runs from)",
    )
    parser.add_argument(
        "--wheel",
        type=Path,
        default=None,
        metavar="FILE",
        help="pip-install this wheel instead of the checkout (unit and config still from DIR)",
    )
    parser.add_argument(
        "--wheelhouse",
        type=Path,
        default=None,
        metavar="DIR",
        help="install offline from this directory of wheels (pip --no-index --find-links): "
        "rovapp's and every dependency's, made where there is internet with `pip wheel -w DIR`",
    )
    parser.add_argument(
        "--force",
        action="store_true",
        help="reinstall when the same version is installed from other contents (refused "
        "otherwise: pip would keep the old files)",
    )
    parser.add_argument(
        "--root",
        type=Path,
        default=Path("/"),
        metavar="DIR",
        help="install into this directory tree; commands are printed instead of run",
    )
    parser.add_argument(
        "--dry-run", action="store_true", help="show what would change and change nothing"
    )
    parser.add_argument(
        "--no-restart",
        dest="restart",
        action="store_false",
        help="do not restart a running service after an upgrade",
    )
    parser.add_argument(
        "--python", default="python3", help="interpreter that creates the venv (default: python3)"
    )
    parser.set_defaults(handler=run)


def _default_source() -> Path:
    import rovapp
    from rovapp.errors import UsageError

    project = Path(rovapp.__file__).resolve().parent.parent
    if not (project / "pyproject.toml").is_file():
        msg = "this rovapp is not running from a checkout; pass --source DIR"
        raise UsageError(msg)
    return project


def run(args: argparse.Namespace) -> int:
    """Run the installer and print what it changed (and the commands, when not run)."""
    from rovapp.ops.install import Installer, InstallLayout, InstallSource

    source = InstallSource.from_checkout(args.source or _default_source(), args.wheel)
    installer = Installer(
        source,
        args.root,
        InstallLayout(python=args.python),
        dry_run=args.dry_run,
        restart=args.restart,
        wheelhouse=args.wheelhouse,
        force=args.force,
    )
    report = installer.run()
    for change in report.changes:
        print(change)
    for note in report.notes:
        print(f"note: {note}")
    if not installer.live and report.commands:
        print("commands (not run):" if args.dry_run else "commands recorded (not run):")
        for argv in report.commands:
            print("  " + shlex.join(argv))
    if not report.changed:
        print("nothing to do: already installed")
    elif args.dry_run:
        print("dry run: nothing was changed")
    else:
        print(f"installed rovapp {installer.source.version}")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """``python3 -m rovapp.commands.install_service``: the installer without rovapp's dependencies.

    A fresh Raspberry Pi has only the system Python; this entry point imports nothing beyond the
    standard library, so the first install needs no venv and no pip.
    """
    from rovapp.errors import RovappError

    parser = argparse.ArgumentParser(prog="rovapp")
    register(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(["install-service", *(sys.argv[1:] if argv is None else argv)])
    try:
        return run(args)
    except RovappError as exc:
        print(f"rovapp: error: {exc}", file=sys.stderr)
        return exc.exit_code


if __name__ == "__main__":
    sys.exit(main())
