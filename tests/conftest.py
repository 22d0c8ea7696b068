"""Test-wide fixtures: structlog reset, the fixture plugin distribution; background missions."""

from __future__ import annotations

import tomllib
from collections.abc import Iterator
from pathlib import Path

import pytest
import structlog

from tests.demo.background_missions import BACKGROUND
from tests.helpers import PLUGIN_DIST

ROOT = Path(__file__).resolve().parents[1]


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Tests marked ``background_missions`` run last; their missions start now, at nice 19.

    See tests/demo/background_missions.py: the acceptance missions use the CPU the rest of the
    suite leaves idle instead of adding their ~6 CPU-minutes to the run's wall time.
    """
    late = [item for item in items if item.get_closest_marker("background_missions")]
    if not late:
        return
    items[:] = [item for item in items if item not in late] + late
    if config.option.collectonly:
        return
    data = tomllib.loads((ROOT / "config.toml").read_text(encoding="utf-8"))
    BACKGROUND.start(data, [item.callspec.params["direction"] for item in late])  # type: ignore[attr-defined]


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_protocol(item: pytest.Item, nextitem: pytest.Item | None) -> Iterator[None]:
    """Background missions stop while a test against the real firmware runs (wall clock).

    From its set-up (the firmware's boot) to its teardown.
    """
    wall_clock = item.get_closest_marker("sitl") is not None
    if wall_clock:
        BACKGROUND.pause()
    try:
        yield
    finally:
        if wall_clock:
            BACKGROUND.resume()


def pytest_sessionfinish(session: pytest.Session, exitstatus: int) -> None:
    """Stop the background missions' workers (also after -x or Ctrl-C)."""
    BACKGROUND.close()


@pytest.fixture(autouse=True)
def _reset_structlog() -> Iterator[None]:
    yield
    structlog.reset_defaults()


@pytest.fixture
def plugin_path(monkeypatch: pytest.MonkeyPatch) -> Path:
    """Make the fixture plugin distribution importable and return its folder."""
    monkeypatch.syspath_prepend(str(PLUGIN_DIST))
    return PLUGIN_DIST
