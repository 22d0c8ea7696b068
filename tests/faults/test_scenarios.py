"""One lockstep fault scenario per test, asserted on what the simulated autopilot received."""

from __future__ import annotations

from typing import Any

import pytest

from rovapp.sim.fault_scenarios import SCENARIOS, ScenarioResult, run_scenario


@pytest.mark.parametrize("sc", SCENARIOS, ids=[sc.name for sc in SCENARIOS])
async def test_failsafe_scenario(
    sc: Any, shipped_config: dict[str, Any], failsafe_results: dict[str, ScenarioResult]
) -> None:
    result = await run_scenario(sc, shipped_config)
    failsafe_results[sc.name] = result
    assert result.passed, f"{sc.name}: {result.detail}; events {result.events}"
    if sc.expect != "none":
        assert result.reaction_s is not None and result.reaction_s <= sc.bound_s
    transitions = [e for e in result.events if e.fault == sc.fault]
    if sc.fault is not None:
        # Every transition is an event with a count; the first activation is count 1.
        assert transitions[0].active and transitions[0].count == 1
