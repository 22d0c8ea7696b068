"""The shipped config.toml is valid and complete: it spells out every effective key."""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Any

import pytest

from rovapp.config import load_config

ROOT = Path(__file__).resolve().parents[2]


def _keys(data: dict[str, Any], prefix: str = "") -> set[str]:
    out: set[str] = set()
    for key, value in data.items():
        path = f"{prefix}.{key}" if prefix else key
        if isinstance(value, dict):
            out |= _keys(value, path)  # an empty table spells out nothing
        elif value is None:
            continue  # TOML has no null: an absent key is the default None
        else:
            out.add(path)
    return out


def test_shipped_config_is_valid_and_complete() -> None:
    loaded = load_config(ROOT / "config.toml")
    written = _keys(tomllib.loads((ROOT / "config.toml").read_text(encoding="utf-8")))
    effective = _keys(loaded.effective())
    missing = sorted(effective - written)
    assert not missing, f"config.toml does not spell out: {missing}"


def _value_at(data: dict[str, Any], path: str) -> Any:
    node: Any = data
    for part in path.split("."):
        if not isinstance(node, dict) or part not in node:
            return "<absent>"
        node = node[part]
    return node


@pytest.mark.parametrize(
    "excerpt", sorted(p.name for p in (ROOT / "docs").glob("*-config.toml")), ids=str
)
def test_docs_config_excerpts_match_config_toml(excerpt: str) -> None:
    """docs/*-config.toml quote config.toml section by section: every quoted value must be
    config.toml's (they drifted once, unnoticed)."""
    quoted = tomllib.loads((ROOT / "docs" / excerpt).read_text(encoding="utf-8"))
    shipped = tomllib.loads((ROOT / "config.toml").read_text(encoding="utf-8"))
    differ = {
        path: (_value_at(quoted, path), _value_at(shipped, path))
        for path in sorted(_keys(quoted))
        if _value_at(quoted, path) != _value_at(shipped, path)
    }
    assert quoted, f"{excerpt} quotes nothing"
    assert not differ, f"{excerpt} (quoted, config.toml): {differ}"
