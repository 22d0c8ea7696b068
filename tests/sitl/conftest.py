"""Fixtures for tests against the real ArduSub firmware (SITL), see rovapp.testing_sitl.

The tests skip unless ``ROVAPP_SITL`` names a ``run-sitl`` launcher. Every test gets a fresh
firmware (``sitl``; boot to first HEARTBEAT takes well under a second, arming is accepted about
2 s later) with three clients, one per MAVLink TCP port:

- ``override_client`` on SERIAL0: the stand-in for rovapp's output (sysid 255, compid 191);
  rovapp itself takes this port in the lifecycle tests;
- ``observer`` on SERIAL1: records RC_CHANNELS / SERVO_OUTPUT_RAW at 50 Hz and HEARTBEATs;
- ``pilot`` on SERIAL2: the topside GCS (sysid 255, compid 190), HEARTBEAT and MANUAL_CONTROL.

Boot-time parameters: parametrize ``sitl`` indirectly with a dict, e.g.
``@pytest.mark.parametrize("sitl", [{"SIM_RC_FAIL": 1}], indirect=True)``.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest

from rovapp.testing_sitl import (
    GcsPilot,
    Observer,
    OverrideClient,
    SitlProcess,
    find_sitl,
    sitl_skip_reason,
)


def pytest_configure(config: pytest.Config) -> None:
    # Registered here because only these tests use it (pyproject has --strict-markers).
    config.addinivalue_line(
        "markers", "sitl: runs against the real ArduSub SITL firmware (needs ROVAPP_SITL)"
    )


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    here = Path(__file__).parent
    for item in items:
        if here in item.path.parents:
            item.add_marker(pytest.mark.sitl)


@pytest.fixture(scope="session")
def sitl_launcher() -> Path:
    """The launcher named by ROVAPP_SITL (skips the test when there is none)."""
    launcher = find_sitl()
    if launcher is None:
        pytest.skip(sitl_skip_reason())
    return launcher


@pytest.fixture
def sitl(request: pytest.FixtureRequest, sitl_launcher: Path) -> Iterator[SitlProcess]:
    """A fresh firmware at real-time speed, ended (process group) after the test."""
    params: dict[str, float] = getattr(request, "param", None) or {}
    with SitlProcess(sitl_launcher, params=params) as process:
        yield process


@pytest.fixture
def pilot(sitl: SitlProcess) -> Iterator[GcsPilot]:
    """The topside pilot on SERIAL2 (HEARTBEAT at 1 Hz; MANUAL_CONTROL when told)."""
    with GcsPilot(sitl.ports.serial2) as client:
        yield client


@pytest.fixture
def observer(sitl: SitlProcess) -> Iterator[Observer]:
    """The recorder on SERIAL1 (RC_CHANNELS and SERVO_OUTPUT_RAW at 50 Hz)."""
    with Observer(sitl.ports.serial1, rate_hz=50.0) as client:
        yield client


@pytest.fixture
def override_client(sitl: SitlProcess) -> Iterator[OverrideClient]:
    """rovapp's stand-in on SERIAL0 (RC_CHANNELS_OVERRIDE at 40 Hz when told)."""
    with OverrideClient(sitl.ports.serial0, override_hz=40.0, rate_hz=50.0) as client:
        yield client
