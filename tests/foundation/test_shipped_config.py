"""The shipped config.toml is valid and complete: it spells out every effective key."""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Any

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
