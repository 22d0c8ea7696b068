"""Test-wide fixtures: structlog reset, the fixture plugin distribution."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest
import structlog

from tests.helpers import PLUGIN_DIST


@pytest.fixture(autouse=True)
def _reset_structlog() -> Iterator[None]:
    yield
    structlog.reset_defaults()


@pytest.fixture
def plugin_path(monkeypatch: pytest.MonkeyPatch) -> Path:
    """Make the fixture plugin distribution importable and return its folder."""
    monkeypatch.syspath_prepend(str(PLUGIN_DIST))
    return PLUGIN_DIST
