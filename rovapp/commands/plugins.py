"""``rovapp plugins``: list every installed behaviour and sensor plugin."""

from __future__ import annotations

import argparse
import json

__all__ = ["register"]


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the ``plugins`` command."""
    parser = sub.add_parser(
        "plugins",
        help="list installed plugins with their distribution and version",
        description="List every behaviour and sensor plugin found through entry points "
        "(groups rovapp.behaviours and rovapp.sensors), validated as `rovapp run` would.",
    )
    parser.add_argument("--json", action="store_true", help="print a JSON list")
    parser.set_defaults(handler=_run)


def _run(args: argparse.Namespace) -> int:
    from rovapp.plugins import PluginRegistry

    registry = PluginRegistry.discover()
    rows = [info.as_dict() for info in registry]
    if args.json:
        print(json.dumps(rows, indent=2))
        return 0
    if not rows:
        print("no plugins installed")
        return 0
    widths = [max(len(r[k]) for r in rows) for k in ("kind", "name", "distribution", "version")]
    for r in rows:
        cells = [
            r[k].ljust(w)
            for k, w in zip(("kind", "name", "distribution", "version"), widths, strict=True)
        ]
        print("  ".join(cells) + "  " + r["entry_point"])
    return 0
