"""RC_OVERRIDE_TIME read from the vehicle before arming: warn or refuse when a dead link drives on.

Against the simulator's emulated ArduSub (PARAM_REQUEST_READ → PARAM_VALUE), on the app's real
start-up path (``run_lockstep`` builds the same parts as ``rovapp run``).
"""

from __future__ import annotations

import asyncio
import tomllib
from pathlib import Path
from typing import Any

import pytest
import structlog

from rovapp.bus import Bus
from rovapp.clock import VirtualClock
from rovapp.config import parse_config
from rovapp.demo import variants
from rovapp.demo.lockstep import run_lockstep
from rovapp.sim.config import SimConfig
from rovapp.sim.runner import SimRunner
from rovapp.sim.transports import MemoryDatagramPair
from rovapp.vehicle.config import VehicleConfig
from rovapp.vehicle.link import VehicleLink
from rovapp.vehicle.params import ParamCheckError, check_rc_override_time, read_param

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def shipped() -> dict[str, Any]:
    return tomllib.loads((ROOT / "config.toml").read_text(encoding="utf-8"))


async def _start(
    shipped: dict[str, Any], param: float, check: str
) -> tuple[Any, bool, list[dict[str, Any]]]:
    armed = False

    def watch(now: float, runner: SimRunner, app: Any) -> None:
        nonlocal armed
        armed |= runner.autopilot.armed

    overrides = {
        "sim.endpoints.autopilot.rc_override_time": param,
        "vehicle.rc_override_time_check": check,
    }
    loaded = parse_config(variants.apply(shipped, overrides), "config.toml")
    with structlog.testing.capture_logs() as logs:
        result = await run_lockstep(loaded, max_sim_s=8.0, step_s=0.05, on_step=watch)
    return result, armed, logs


def _events(logs: list[dict[str, Any]], name: str) -> list[dict[str, Any]]:
    return [e for e in logs if e["event"] == name]


@pytest.mark.parametrize(
    ("param", "problem"),
    [(3.0, "keeps driving on our last command for 3 s"), (0.0, "disables"), (-1.0, "never")],
)
async def test_refuse_does_not_arm_when_the_vehicle_breaks_the_promise(
    shipped: dict[str, Any], param: float, problem: str
) -> None:
    result, armed, logs = await _start(shipped, param, "refuse")
    assert result.exit_status == 1 and not armed and not result.app.ready.is_set()
    (refused,) = _events(logs, "rc_override_time_refused")
    assert refused["value_s"] == param and refused["max_s"] == 0.5
    assert problem in refused["problem"] and "param set RC_OVERRIDE_TIME 0.5" in refused["fix"]
    failed = _events(logs, "failed")  # an expected failure: one line with its cause
    assert failed and failed[0]["kind"] == "ParamCheckError" and failed[0]["exit_code"] == 1


async def test_warn_arms_anyway_and_logs_a_structured_warning(shipped: dict[str, Any]) -> None:
    result, armed, logs = await _start(shipped, 3.0, "warn")  # ArduSub's default
    assert armed and result.exit_status == 0
    (warning,) = _events(logs, "rc_override_time_too_long")
    assert warning["log_level"] == "warning" and warning["value_s"] == 3.0
    assert result.app.parts.vehicle[1].rc_override_time == 3.0


async def test_a_vehicle_set_to_half_a_second_arms_under_refuse(shipped: dict[str, Any]) -> None:
    result, armed, logs = await _start(shipped, 0.5, "refuse")
    assert armed and result.exit_status == 0
    assert [e["value_s"] for e in _events(logs, "rc_override_time_ok")] == [0.5]
    assert not _events(logs, "rc_override_time_too_long")


async def _drive(clock: VirtualClock, coro: Any) -> Any:
    task = asyncio.ensure_future(coro)
    while not task.done():
        await clock.advance(0.1)
    return task.result()


async def test_no_answer_counts_as_breaking_it_and_off_reads_nothing() -> None:
    clock = VirtualClock()
    pair = MemoryDatagramPair()
    requests: list[bytes] = []
    pair.sim.set_handler(requests.append)  # an autopilot (or router) that never answers
    config = VehicleConfig(connection="memory:x", rc_override_time_check="refuse")
    async with VehicleLink(config, Bus(clock), clock, transport=pair.app) as link:
        with (
            structlog.testing.capture_logs(),
            pytest.raises(ParamCheckError, match="cannot read it"),
        ):
            await _drive(clock, check_rc_override_time(link, structlog.get_logger()))
        asked = sum(1 for r in requests if r[7:10] == b"\x14\x00\x00")  # PARAM_REQUEST_READ 20
        assert asked == 1 + config.command_retries
        link.config = config.model_copy(update={"rc_override_time_check": "off"})
        before = len(requests)
        assert await check_rc_override_time(link, structlog.get_logger()) is None
        assert len(requests) == before


async def test_read_param_gets_the_emulators_value() -> None:
    clock = VirtualClock()
    runner = SimRunner(SimConfig(), clock, serve=False)
    config = VehicleConfig(connection="memory:x")
    end = runner.memory_link("mavlink")
    async with VehicleLink(config, Bus(clock), clock, transport=end) as link:
        assert await _drive(clock, read_param(link, "RC_OVERRIDE_TIME")) == 3.0
        assert await _drive(clock, read_param(link, "FS_PILOT_TIMEOUT")) == 3.0


async def test_shorter_than_two_output_periods_arms_but_warns(shipped: dict[str, Any]) -> None:
    result, armed, logs = await _start(shipped, 0.06, "refuse")
    assert armed and result.exit_status == 0
    (short,) = _events(logs, "rc_override_time_short")
    assert short["value_s"] == pytest.approx(0.06) and short["output_period_s"] == 0.05
