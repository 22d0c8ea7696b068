"""Bus messages as JSON, and JSON Schemas derived from the message dataclasses.

The recorder, the live view and the status server all need the same two things: a message as a
JSON-compatible value, and (for MCAP and Foxglove) a JSON Schema of its type. Both are derived from
the dataclass fields and their annotations, so a new message class needs no extra code.

JSON has no NaN or infinity: such floats (a sonar beam without a return) become ``null``.
Enums become their values, nested dataclasses objects, dicts keyed by enums objects keyed by value.
"""

from __future__ import annotations

import dataclasses
import fnmatch
import json
import math
import types
import typing
from collections.abc import Iterable, Mapping, Sequence
from enum import Enum
from typing import Any

from rovapp.bus import Topic
from rovapp.messages import Topics

__all__ = [
    "builtin_topics",
    "dumps",
    "json_schema",
    "select_topics",
    "to_jsonable",
]


def to_jsonable(value: Any) -> Any:
    """``value`` as plain JSON types (dict, list, str, float, int, bool, None)."""
    if value is None or isinstance(value, (bool, int, str)):
        return value.value if isinstance(value, Enum) else value
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, Enum):
        return to_jsonable(value.value)
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: to_jsonable(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, Mapping):
        return {str(to_jsonable(k)): to_jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [to_jsonable(v) for v in value]
    msg = f"cannot encode {type(value).__name__} as JSON"
    raise TypeError(msg)


def dumps(value: Any) -> bytes:
    """Compact UTF-8 JSON of ``value`` (via :func:`to_jsonable`)."""
    return json.dumps(to_jsonable(value), separators=(",", ":"), allow_nan=False).encode()


def _schema_of(annotation: Any, defs: dict[str, Any]) -> dict[str, Any]:
    origin = typing.get_origin(annotation)
    args = typing.get_args(annotation)
    if annotation is type(None):
        return {"type": "null"}
    if origin in (typing.Union, types.UnionType):
        return {"anyOf": [_schema_of(a, defs) for a in args]}
    if annotation is bool:
        return {"type": "boolean"}
    if annotation is int:
        return {"type": "integer"}
    if annotation is float:
        return {"type": "number", "description": "null when not finite"}
    if annotation is str:
        return {"type": "string"}
    if isinstance(annotation, type) and issubclass(annotation, Enum):
        return {"type": "string", "enum": [str(m.value) for m in annotation]}
    if isinstance(annotation, type) and dataclasses.is_dataclass(annotation):
        return _object_schema(annotation, defs)
    if origin in (tuple, list, Sequence):
        item = args[0] if args else Any
        return {"type": "array", "items": _schema_of(item, defs) if item is not Any else {}}
    if origin in (dict, Mapping):
        value = args[1] if len(args) == 2 else Any
        props = {"additionalProperties": _schema_of(value, defs) if value is not Any else {}}
        key = args[0] if args else str
        if isinstance(key, type) and issubclass(key, Enum):
            props["propertyNames"] = {"enum": [str(m.value) for m in key]}
        return {"type": "object", **props}
    return {}


def _object_schema(cls: type[Any], defs: dict[str, Any]) -> dict[str, Any]:
    hints = typing.get_type_hints(cls)
    fields = dataclasses.fields(cls)
    properties = {f.name: _schema_of(hints[f.name], defs) for f in fields}
    return {
        "type": "object",
        "title": cls.__name__,
        "properties": properties,
        "required": [f.name for f in fields],
    }


def json_schema(cls: type[Any]) -> dict[str, Any]:
    """The JSON Schema (draft 2020-12) of a message dataclass, as Foxglove reads it.

    Raises:
        TypeError: ``cls`` is not a dataclass.
    """
    if not (isinstance(cls, type) and dataclasses.is_dataclass(cls)):
        msg = f"{cls!r} is not a message dataclass"
        raise TypeError(msg)
    schema = _object_schema(cls, {})
    doc = (cls.__doc__ or "").strip().splitlines()
    return {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        **schema,
        "description": doc[0] if doc else cls.__name__,
    }


def builtin_topics() -> list[Topic[Any]]:
    """Every topic declared on :class:`~rovapp.messages.Topics`, by name."""
    found = [v for v in vars(Topics).values() if isinstance(v, Topic)]
    return sorted(found, key=lambda t: t.name)


def select_topics(patterns: Iterable[str], known: Iterable[Topic[Any]]) -> list[Topic[Any]]:
    """The known topics matching any of ``patterns`` (exact names or shell-style globs).

    Raises:
        ValueError: an exact name (no wildcard) names no known topic — a typo must not silently
            record nothing.
    """
    known = list(known)
    names = {t.name for t in known}
    chosen: dict[str, Topic[Any]] = {}
    for pattern in patterns:
        if not any(ch in pattern for ch in "*?[") and pattern not in names:
            msg = f"unknown topic {pattern!r}; known: {', '.join(sorted(names))}"
            raise ValueError(msg)
        for topic in known:
            if fnmatch.fnmatchcase(topic.name, pattern):
                chosen[topic.name] = topic
    return [chosen[n] for n in sorted(chosen)]
