from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Any

import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="session")
def shipped_config() -> dict[str, Any]:
    """The raw data of the shipped config.toml (variants are overrides of it)."""
    return tomllib.loads((ROOT / "config.toml").read_text(encoding="utf-8"))
