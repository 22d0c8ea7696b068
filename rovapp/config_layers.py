"""Config layering: several files, a drop-in directory and ``--set KEY=VALUE``, merged in order.

A configuration is a stack of *layers*, lowest first: the ``--config`` files in the order given,
then the ``*.toml`` files of a drop-in directory (``--config-dir``; the service's is
``/etc/rovapp/config.d``) in name order, then each ``--set KEY=VALUE``. A later layer overrides
an earlier one: tables are merged key by key, any other value — an array too, including an
array of tables such as ``[[arbiter.rules]]`` — is replaced as a whole.

The merged data is validated once, as one file would be; every key path remembers the layer
that set it last, so an error names the overlay file (or the ``--set``) that brought the bad
value, and ``rovapp config show`` prints where each value came from.
"""

from __future__ import annotations

import copy
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rovapp.config import LoadedConfig, parse_config, read_toml
from rovapp.errors import ConfigError
from rovapp.packaged import resolve_path
from rovapp.plugins import PluginRegistry

__all__ = [
    "ConfigSpec",
    "Layer",
    "Layered",
    "LoadedLayers",
    "drop_in_files",
    "load_layered",
    "merge_layers",
    "parse_set",
    "read_layers",
]

#: One key of a ``--set`` path: TOML's bare-key characters.

KeyPath = tuple[str, ...]


@dataclass(frozen=True)
class Layer:
    """One source of config data: a file, or one ``--set``."""

    source: str
    data: Mapping[str, Any]


@dataclass(frozen=True)
class ConfigSpec:
    """What the command line asked for: files, a drop-in directory, ``--set`` assignments."""

    files: tuple[Path, ...] = ()
    sets: tuple[str, ...] = ()
    directory: Path | None = None


def parse_set(text: str, flag: str = "--set") -> Layer:
    """``KEY=VALUE`` as a layer: a TOML dotted key and a TOML value (else a bare string).

    ``app.log_level=debug`` and ``app.log_level="debug"`` both give the string ``debug``;
    ``app.control_rate_hz=10`` an integer, ``app.control_trigger=[]`` an empty array. The
    key's parts are bare or quoted TOML keys: ``axes.keys."safety.wall_corner_m"=[0.3]``
    names a key with a dot in it.

    Args:
        text: the option's value.
        flag: the option it came with, named in the layer's source and in errors.

    Raises:
        ConfigError: no ``=``, or a key that is not a TOML dotted key.
    """
    source = f"{flag} {text}"
    key, sep, raw = text.partition("=")
    parts = _key_parts(key) if sep else None
    if parts is None:
        raise ConfigError(
            source,
            "expected KEY=VALUE with KEY a dotted key path of letters, digits, _ and - "
            f'or "quoted" parts (e.g. {flag} app.log_level=debug)',
        )
    value: Any
    try:
        value = tomllib.loads(f"v = {raw.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw.strip()  # not a TOML value: the text itself, as a string
    data: dict[str, Any] = {parts[-1]: value}
    for part in reversed(parts[:-1]):
        data = {part: data}
    return Layer(source, data)


def _key_parts(key: str) -> list[str] | None:
    """The parts of a TOML dotted key (bare or quoted parts); ``None`` if ``key`` is not one."""
    if not key.strip() or any(c in key for c in "\r\n"):
        return None
    try:  # TOML's own reading of the key, so quoting works as in a config file
        node: Any = tomllib.loads(f"{key.strip()} = 0")
    except tomllib.TOMLDecodeError:
        return None
    parts: list[str] = []
    while isinstance(node, dict) and len(node) == 1:
        ((part, node),) = node.items()
        parts.append(part)
    return parts if parts and node == 0 else None


def drop_in_files(directory: Path) -> list[Path]:
    """The ``*.toml`` files of a drop-in directory, in name order (hidden files skipped).

    Raises:
        ConfigError: the directory does not exist or cannot be listed.
    """
    try:
        entries = list(directory.iterdir())
    except FileNotFoundError:
        raise ConfigError(str(directory), "config directory not found") from None
    except NotADirectoryError:
        raise ConfigError(str(directory), "not a directory (--config-dir)") from None
    except OSError as exc:
        raise ConfigError(str(directory), f"cannot list: {exc.strerror}") from None
    files = [p for p in entries if p.suffix == ".toml" and not p.name.startswith(".")]
    return sorted((p for p in files if p.is_file()), key=lambda p: p.name)


def read_layers(spec: ConfigSpec) -> list[Layer]:
    """Read every layer of ``spec``, lowest first.

    Raises:
        ConfigError: a file is missing or not TOML, the directory is missing, a bad ``--set``.
    """
    paths = list(spec.files)
    if spec.directory is not None:
        paths += drop_in_files(spec.directory)
    # package:config.toml and the like: a file shipped in rovapp/data (rovapp.packaged)
    layers = [Layer(str(p), read_toml(resolve_path(str(p)))) for p in paths]
    return layers + [parse_set(s) for s in spec.sets]


@dataclass
class Layered:
    """Merged layer data and, per value (not per table), the layer that set it last."""

    layers: tuple[str, ...]
    data: dict[str, Any] = field(default_factory=dict)
    origins: dict[KeyPath, str] = field(default_factory=dict)

    @property
    def main(self) -> str:
        """The lowest layer (the main file), named where a message needs one file."""
        return self.layers[0] if self.layers else "<defaults>"

    def set_by(self, path: Sequence[str | int]) -> str | None:
        """The layer that set the value at ``path`` (or the array holding it); None: a default."""
        keys = _keys(path)
        for n in range(len(keys), 0, -1):
            found = self.origins.get(keys[:n])
            if found is not None:
                return found
        return None

    def origin(self, path: Sequence[str | int]) -> str | None:
        """Who set ``path``: its layer, for a table the layers that set values in it (``a + b``).

        None when no layer did (the value is a default).
        """
        found = self.set_by(path)
        if found is not None:
            return found
        keys = _keys(path)
        inside = {s for p, s in self.origins.items() if p[: len(keys)] == keys}
        return " + ".join(s for s in dict.fromkeys(self.layers) if s in inside) or None

    def source_of(self, path: Sequence[str | int]) -> str:
        """The layer to name in an error about ``path``.

        Its :meth:`origin`; for a key no layer set (a required key missing from a table), the
        origin of the nearest table around it that a layer wrote; else the main file.
        """
        keys = _keys(path)
        for n in range(len(keys), -1, -1):
            found = self.origin(keys[:n])
            if found is not None:
                return found
        return self.main


def _keys(path: Sequence[str | int]) -> KeyPath:
    # An array index ends the path: arrays are replaced as a whole, never merged.
    out: list[str] = []
    for part in path:
        if not isinstance(part, str):
            break
        out.append(part)
    return tuple(out)


def merge_layers(layers: Sequence[Layer]) -> Layered:
    """Merge ``layers`` in order: tables key by key, every other value replaced."""
    merged = Layered(tuple(layer.source for layer in layers))
    for layer in layers:
        _merge_into(merged, merged.data, layer.data, (), layer.source)
    return merged


def _merge_into(
    merged: Layered, target: dict[str, Any], data: Mapping[str, Any], at: KeyPath, source: str
) -> None:
    for key, value in data.items():
        path = (*at, key)
        old = target.get(key)
        if isinstance(value, Mapping) and isinstance(old, dict):
            _merge_into(merged, old, value, path, source)
            continue
        # replaced as a whole: what the lower layers set in or at this key is gone
        for stale in [p for p in merged.origins if p[: len(path)] == path]:
            del merged.origins[stale]
        if isinstance(value, Mapping):
            target[key] = {}
            _merge_into(merged, target[key], value, path, source)
        else:
            target[key] = copy.deepcopy(value)
            merged.origins[path] = source


@dataclass(frozen=True)
class LoadedLayers:
    """A validated layered configuration and where each of its values came from."""

    loaded: LoadedConfig
    layered: Layered


def load_layered(spec: ConfigSpec, registry: PluginRegistry | None = None) -> LoadedLayers:
    """Read, merge and validate the layers of ``spec``.

    Raises:
        ConfigError: naming the layer (file or ``--set``) that brought the bad value.
    """
    layered = merge_layers(read_layers(spec))
    loaded = parse_config(layered.data, layered.main, registry, source_of=layered.source_of)
    return LoadedLayers(loaded, layered)
