"""The journal of a stop, as the whole app writes it (issue 20: "stopping" twice, neutral after
disarmed, errors for a link already known lost).

The parts ``rovapp run`` builds, against the simulator in lockstep: one stop is one "stopping"
line, then the disarm, and nothing of the output stage after it; an idle service says "not
engaged" once; a lost link ends with warnings that say why, and the one ``failed`` line.
"""

from __future__ import annotations

import asyncio
import tomllib
from pathlib import Path
from typing import Any

import pytest
import structlog

from rovapp.app import App
from rovapp.config import parse_config
from rovapp.demo.fault_scenarios import run_scenario, scenario
from rovapp.demo.lockstep import run_lockstep

ROOT = Path(__file__).resolve().parents[2]
STOPPING = "output stopping: neutral, then disarm"
IDLE = "output stopping: not engaged, nothing sent"


@pytest.fixture(scope="module")
def shipped() -> dict[str, Any]:
    return tomllib.loads((ROOT / "config.toml").read_text(encoding="utf-8"))


def output_events(logs: list[dict[str, Any]]) -> list[dict[str, Any]]:
    return [e for e in logs if e.get("component") == "vehicle.output"]


async def sigterm_after(shipped: dict[str, Any], start: str, at_s: float) -> list[dict[str, Any]]:
    """Run the shipped mission, stop it as SIGTERM does ``at_s`` after it is ready; its logs."""
    loaded = parse_config(shipped, "config.toml")
    stop = asyncio.Event()

    def on_step(now: float, runner: Any, app: App) -> None:
        if app.ready.is_set() and now > at_s:
            stop.set()

    with structlog.testing.capture_logs() as logs:
        result = await run_lockstep(
            loaded, max_sim_s=30.0, step_s=0.1, on_step=on_step, stop=stop, start=start
        )
    assert result.exit_status == 0
    return logs


async def test_sigterm_while_running_is_one_stop_neutral_then_disarmed(
    shipped: dict[str, Any],
) -> None:
    logs = await sigterm_after(shipped, "immediate", 3.0)
    assert "armed" in [e["event"] for e in logs]  # it was driving the vehicle
    (stopping,) = events = output_events(logs)
    assert stopping["event"] == STOPPING and stopping["log_level"] == "warning"
    order = [e["event"] for e in logs if e["event"] in (STOPPING, "disarmed", "stopped")]
    assert order == [STOPPING, "disarmed", "stopped"]
    assert events == [stopping]  # nothing of the output stage after the disarm


async def test_sigterm_while_idle_says_not_engaged_once(shipped: dict[str, Any]) -> None:
    logs = await sigterm_after(shipped, "operator", 2.0)
    (idle,) = output_events(logs)
    assert idle["event"] == IDLE and idle["reason"] == "app shutdown"
    assert "disarmed" not in [e["event"] for e in logs]


async def test_a_lost_link_is_one_stop_and_its_failures_are_warnings_with_the_reason(
    shipped: dict[str, Any],
) -> None:
    with structlog.testing.capture_logs() as logs:
        await run_scenario(scenario("mavlink_link_down_10s"), shipped)
    out = output_events(logs)
    assert [e["event"] for e in out].count(STOPPING) == 1
    assert [e for e in out if e["log_level"] == "error"] == []
    failed = [e for e in out if e["event"] == "disarm on stop failed"]
    assert failed and all(e["reason"] == "autopilot link lost" for e in failed)
    assert all(e["log_level"] == "warning" for e in failed)
    # The errors are the link's own and the app's one last line.
    errors = [(e.get("component"), e["event"]) for e in logs if e["log_level"] == "error"]
    assert errors == [("vehicle.link", "autopilot heartbeat lost"), ("app", "failed")]
