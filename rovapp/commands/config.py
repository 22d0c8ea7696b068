"""``rovapp config check [FILE...]`` and ``rovapp config show [FILE...]``.

Both take the config layers every command takes (several files, ``--config-dir``, ``--set``;
see :mod:`rovapp.config_layers`) and validate the merged result.
"""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

from rovapp.commands._common import add_config_argument, load_from_args

__all__ = ["register", "to_toml"]


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the ``config`` command."""
    parser = sub.add_parser(
        "config", help="validate or print the configuration", description=__doc__
    )
    actions = parser.add_subparsers(dest="action", metavar="ACTION", required=True)
    check = actions.add_parser(
        "check",
        help="validate the merged config; exit 0 if valid, 2 with the problem",
        description="Validate FILE (and its overlays) as `rovapp run` would; print a warning "
        "for rule-base combinations no arbiter rule covers.",
    )
    add_config_argument(check, positional=True)
    check.set_defaults(handler=_check)
    show = actions.add_parser(
        "show",
        help="print the effective config: defaults filled in, each value's source",
        description="Print the merged configuration with every default filled in, as TOML "
        "(itself a valid config). Each value's comment names the layer that set it: a file, "
        "a --set, or `default`.",
    )
    add_config_argument(show, positional=True)
    show.add_argument(
        "--json", action="store_true", help="print the values as JSON (no sources, no rules)"
    )
    show.add_argument(
        "--describe",
        action="store_true",
        help="add each field's description and rule (bounds, allowed values) to its comment",
    )
    show.add_argument(
        "--section",
        metavar="NAME",
        help="print only this section, described (e.g. sim, behaviours, sim.endpoints, "
        "behaviours.depth); a wrong name lists the valid ones",
    )
    show.set_defaults(handler=_show)


def _check(args: argparse.Namespace) -> int:
    layers = load_from_args(args)
    loaded = layers.loaded
    advice = loaded.root.arbiter.coverage_warning()
    if advice is not None:
        print(
            f"{layers.layered.source_of(['arbiter', 'rules'])}: warning: {advice}", file=sys.stderr
        )
    names = " + ".join(layers.layered.layers)
    print(f"{names}: ok ({len(loaded.sensors)} sensors, {len(loaded.behaviours)} behaviours)")
    return 0


def _show(args: argparse.Namespace) -> int:
    from rovapp.config_describe import render

    layers = load_from_args(args)
    if args.json and not args.section:
        json.dump(layers.loaded.effective(), sys.stdout, indent=2)
        print()
        return 0
    layered = layers.layered
    text = render(
        layers.loaded,
        layered.origin,
        layered.layers,
        describe=args.describe or args.section is not None,
        section=args.section,
    )
    sys.stdout.write(text)
    return 0


def to_toml(data: dict[str, Any], prefix: str = "") -> str:
    """Render nested dicts as TOML tables (arrays of tables as arrays of inline tables)."""
    from rovapp.config_describe import toml_key, toml_value

    scalars = {k: v for k, v in data.items() if not isinstance(v, dict)}
    tables = {k: v for k, v in data.items() if isinstance(v, dict)}
    lines = []
    if prefix and (scalars or not tables):
        lines.append(f"\n[{prefix}]")
    lines += [f"{toml_key(k)} = {toml_value(v)}" for k, v in scalars.items() if v is not None]
    out = "\n".join(lines) + ("\n" if lines else "")
    for k, v in tables.items():
        out += to_toml(v, f"{prefix}.{toml_key(k)}" if prefix else toml_key(k))
    return out
