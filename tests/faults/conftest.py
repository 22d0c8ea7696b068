"""Collects every fault scenario's result; a complete run regenerates docs/failsafes.md."""

from __future__ import annotations

import tomllib
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from rovapp.demo.failsafe_doc import write_table
from rovapp.demo.fault_scenarios import SCENARIOS, ScenarioResult

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="session")
def shipped_config() -> dict[str, Any]:
    """The raw data of the shipped config.toml (scenarios are overrides of it)."""
    return tomllib.loads((ROOT / "config.toml").read_text(encoding="utf-8"))


@pytest.fixture(scope="session")
def failsafe_results() -> Iterator[dict[str, ScenarioResult]]:
    """Scenario name → result; written as the docs table once every scenario has run."""
    results: dict[str, ScenarioResult] = {}
    yield results
    if all(sc.name in results for sc in SCENARIOS):
        write_table(ROOT / "docs" / "failsafes.md", [results[sc.name] for sc in SCENARIOS])
