"""``rovapp config check FILE`` and ``rovapp config show [FILE]``."""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

from pydantic import BaseModel

from rovapp.commands._common import add_config_argument, config_path
from rovapp.errors import UsageError

__all__ = ["commented_toml", "register", "to_toml"]


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the ``config`` command."""
    parser = sub.add_parser(
        "config", help="validate or print the configuration", description=__doc__
    )
    actions = parser.add_subparsers(dest="action", metavar="ACTION", required=True)
    check = actions.add_parser("check", help="validate FILE; exit 0 if valid, 2 with the problem")
    check.add_argument("file", metavar="FILE", help="config file to validate")
    check.set_defaults(handler=_check)
    show = actions.add_parser("show", help="print the effective config, defaults filled in")
    add_config_argument(show, positional=True)
    show.add_argument("--json", action="store_true", help="print JSON instead of TOML")
    show.add_argument(
        "--section",
        metavar="NAME",
        help="print only this top-level section (e.g. sim), as commented TOML",
    )
    show.set_defaults(handler=_show)


def _check(args: argparse.Namespace) -> int:
    from rovapp.config import load_config

    loaded = load_config(args.file)
    print(f"{loaded.path}: ok ({len(loaded.sensors)} sensors, {len(loaded.behaviours)} behaviours)")
    return 0


def _show(args: argparse.Namespace) -> int:
    from rovapp.config import load_config

    loaded = load_config(config_path(args))
    if args.section:
        section = getattr(loaded.root, args.section, None)
        if not isinstance(section, BaseModel):
            raise UsageError(f"--section {args.section}: not a top-level config section")
        sys.stdout.write(commented_toml(section, args.section).lstrip("\n"))
        return 0
    effective = loaded.effective()
    if args.json:
        json.dump(effective, sys.stdout, indent=2)
        print()
    else:
        sys.stdout.write(to_toml(effective))
    return 0


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float)):
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value)  # a JSON string is a valid TOML basic string
    if isinstance(value, list):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{ " + ", ".join(f"{_key(k)} = {_toml_value(v)}" for k, v in value.items()) + " }"
    if value is None:
        return '""'
    raise TypeError(type(value).__name__)


def _key(key: str) -> str:
    return key if key.replace("_", "").replace("-", "").isalnum() else json.dumps(key)


def to_toml(data: dict[str, Any], prefix: str = "") -> str:
    """Render nested dicts as TOML tables (enough for our config; no arrays of tables)."""
    scalars = {k: v for k, v in data.items() if not isinstance(v, dict)}
    tables = {k: v for k, v in data.items() if isinstance(v, dict)}
    lines = []
    if prefix and (scalars or not tables):
        lines.append(f"\n[{prefix}]")
    lines += [f"{_key(k)} = {_toml_value(v)}" for k, v in scalars.items() if v is not None]
    out = "\n".join(lines) + ("\n" if lines else "")
    for k, v in tables.items():
        out += to_toml(v, f"{prefix}.{_key(k)}" if prefix else _key(k))
    return out


def commented_toml(model: BaseModel, prefix: str) -> str:
    """Render a config model as a TOML table with each field's description as a comment."""
    scalars: list[str] = []
    tables: list[str] = []
    for name, field in type(model).model_fields.items():
        value = getattr(model, name)
        if isinstance(value, BaseModel):
            tables.append(commented_toml(value, f"{prefix}.{name}"))
            continue
        dumped = model.model_dump(mode="json", include={name})[name]
        if dumped is None:
            continue  # TOML has no null: an omitted key means the default, None
        line = f"{_key(name)} = {_toml_value(dumped)}"
        if field.description:
            line = f"{line:<40} # {field.description}"
        scalars.append(line)
    head = f"\n[{prefix}]\n" + "".join(f"{line}\n" for line in scalars)
    return head + "".join(tables)
