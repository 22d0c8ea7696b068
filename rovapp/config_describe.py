"""``rovapp config show`` as annotated TOML: each value with its layer, description and rule.

The effective configuration (every default filled in) is rendered from the validated models, so
what it prints is what the app runs with. Each line's comment names the layer that set the value
(a file or a ``--set``; ``default`` when none did) and, when described, the field's description
and its rule (bounds, allowed values) from the pydantic model — for plugin tables the plugin's
own ``Config`` model. The output is itself valid TOML.
"""

from __future__ import annotations

import json
import types
import typing
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, Literal

import annotated_types as at
from pydantic import BaseModel
from pydantic.fields import FieldInfo

from rovapp.config import LoadedConfig
from rovapp.errors import UsageError

__all__ = ["Block", "blocks", "field_rule", "render", "toml_key", "toml_value"]

Origin = Callable[[Sequence[str]], str | None]


def toml_value(value: Any) -> str:
    """One JSON-mode value as TOML (inline tables and arrays; None as ``""``)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float)):
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value)  # a JSON string is a valid TOML basic string
    if isinstance(value, list):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{ " + ", ".join(f"{toml_key(k)} = {toml_value(v)}" for k, v in value.items()) + " }"
    if value is None:
        return '""'
    raise TypeError(type(value).__name__)


def toml_key(key: str) -> str:
    """A bare key when TOML allows one, else a quoted key."""
    return key if key.replace("_", "").replace("-", "").isalnum() else json.dumps(key)


_BOUNDS: tuple[tuple[type[Any], str, str], ...] = (
    (at.Gt, "gt", ">"),
    (at.Ge, "ge", ">="),
    (at.Lt, "lt", "<"),
    (at.Le, "le", "<="),
    (at.MultipleOf, "multiple_of", "a multiple of"),
    (at.MinLen, "min_length", "length >="),
    (at.MaxLen, "max_length", "length <="),
)


def _literals(annotation: Any) -> list[Any] | None:
    if typing.get_origin(annotation) is Literal:
        return list(typing.get_args(annotation))
    if typing.get_origin(annotation) in {typing.Union, types.UnionType}:
        out: list[Any] = []
        for arg in typing.get_args(annotation):
            if arg is type(None):
                continue
            inner = _literals(arg)
            if inner is None:
                return None
            out += inner
        return out or None
    return None


def field_rule(info: FieldInfo) -> str:
    """What a field allows, from its model: bounds, allowed values; "" when unconstrained."""
    parts: list[str] = []
    choices = _literals(info.annotation)
    if choices is not None:
        parts.append("one of " + ", ".join(json.dumps(c) for c in choices))
    for meta in info.metadata:
        for kind, attr, word in _BOUNDS:
            if isinstance(meta, kind):
                parts.append(f"{word} {getattr(meta, attr)}")
        pattern = getattr(meta, "pattern", None)
        if isinstance(pattern, str):
            parts.append(f"matches {pattern}")
    return ", ".join(parts)


@dataclass
class Block:
    """One TOML table: its key path, whether it is an array element, and its lines."""

    path: tuple[str, ...]
    lines: list[str]
    array: bool = False


def _line(key: str, value: Any, comment: list[str]) -> str:
    line = f"{toml_key(key)} = {toml_value(value)}"
    text = " | ".join(c for c in comment if c)
    return f"{line:<40} # {text}" if text else line


def _comment(info: FieldInfo | None, source: str | None, describe: bool) -> list[str]:
    out = [source or "default"]
    if describe and info is not None:
        out.append(info.description or "")
        rule = field_rule(info)
        out.append(f"allowed: {rule}" if rule else "")
    return out


def _model_blocks(
    model: BaseModel,
    path: tuple[str, ...],
    origin: Origin,
    describe: bool,
    *,
    head: Sequence[str] = (),
    array: bool = False,
    skip: frozenset[str] = frozenset(),
) -> list[Block]:
    block = Block(path, list(head), array)
    subs: list[Block] = []
    dumped = model.model_dump(mode="json")
    for name, info in type(model).model_fields.items():
        if info.exclude or name not in dumped or name in skip:
            continue
        key = info.alias or name
        value = getattr(model, name)
        here = (*path, key)
        if isinstance(value, BaseModel):
            subs += _model_blocks(value, here, origin, describe)
        elif (
            isinstance(value, dict)
            and value
            and all(isinstance(v, BaseModel) for v in value.values())
        ):
            for k, v in value.items():
                subs += _model_blocks(v, (*here, str(k)), origin, describe)
        elif (
            isinstance(value, (list, tuple))
            and value
            and all(isinstance(v, BaseModel) for v in value)
        ):
            for i, v in enumerate(value):  # an array of tables; described once
                subs += _model_blocks(v, here, origin, describe and i == 0, array=True)
        elif dumped[name] is not None:  # TOML has no null: an omitted key means None
            block.lines.append(_line(key, dumped[name], _comment(info, origin(here), describe)))
    return [block, *subs]


def blocks(loaded: LoadedConfig, origin: Origin, describe: bool) -> list[Block]:
    """The effective configuration as TOML tables, in the models' field order."""
    # the plugin tables come from the instances: validated by each plugin's own model
    out = _model_blocks(
        loaded.root, (), origin, describe, skip=frozenset({"sensors", "behaviours"})
    )
    for table, instances in (("sensors", loaded.sensors), ("behaviours", loaded.behaviours)):
        for inst in instances:
            path = (table, inst.name)
            head = [
                _line("plugin", inst.info.name, [origin((*path, "plugin")) or "default"]),
                _line("enabled", True, [origin((*path, "enabled")) or "default"]),
            ]
            out += _model_blocks(inst.config, path, origin, describe, head=head)
    return out


def render(
    loaded: LoadedConfig,
    origin: Origin,
    layers: Sequence[str],
    *,
    describe: bool = False,
    section: str | None = None,
) -> str:
    """The annotated TOML of ``rovapp config show``, whole or one ``section`` (dotted).

    Raises:
        UsageError: no such section; the message lists the valid ones.
    """
    found = blocks(loaded, origin, describe)
    if section is not None:
        want = tuple(section.split("."))
        found = [b for b in found if b.path[: len(want)] == want]
        if not found:
            tops = dict.fromkeys(b.path[0] for b in blocks(loaded, origin, False) if b.path)
            raise UsageError(
                f"--section {section}: no such section; sections: {', '.join(tops)} "
                "(or a table inside one, e.g. sim.endpoints or behaviours.depth)"
            )
    text = f"# layers, later override earlier: {', '.join(layers) or 'none (defaults)'}\n"
    for block in found:
        if not block.path:
            if section is None:
                text += "".join(f"{line}\n" for line in block.lines)
            continue
        if (
            not block.lines
            and not block.array
            and any(b.path[: len(block.path)] == block.path and b is not block for b in found)
        ):
            continue  # a table holding only tables: their headers create it
        name = ".".join(toml_key(k) for k in block.path)
        header = f"[[{name}]]" if block.array else f"[{name}]"
        text += f"\n{header}\n" + "".join(f"{line}\n" for line in block.lines)
    return text
