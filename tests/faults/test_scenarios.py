"""One lockstep fault scenario per test, asserted on what the simulated autopilot received."""

from __future__ import annotations

from typing import Any

import pytest

from rovapp.demo import variants
from rovapp.demo.fault_scenarios import (
    SCENARIOS,
    ScenarioResult,
    false_alarm_run,
    run_scenario,
    scenario,
)
from rovapp.safety.config import SafetyConfig

#: Known gap (2026-12-21, issue 16's closing note): since the emulator's yaw rate loop
#: integrates as ArduSub's does, a dead rear-starboard horizontal is not named within 200 s:
#: the loop makes up most of the lost authority, and the vehicle's drift at corners is stopped
#: by the wall failsafe (pause_hold, so the vehicle is safe) before enough pure, steady turns
#: are sampled. Strict: the day it passes, this marker must go.
_KNOWN_GAPS = {
    "thruster3_dead": "dead-horizontal detector misses thruster 3 on the integrating yaw loop"
}


@pytest.mark.parametrize(
    "sc",
    [
        pytest.param(sc, marks=pytest.mark.xfail(reason=_KNOWN_GAPS[sc.name], strict=True))
        if sc.name in _KNOWN_GAPS
        else sc
        for sc in SCENARIOS
    ],
    ids=[sc.name for sc in SCENARIOS],
)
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
    if sc.fault == "thruster_fault":
        # A dead vertical is named (the roll's sign); a horizontal one only as "horizontal".
        dead = sc.faults[0].target
        assert transitions[0].source == (
            dead if dead in ("thruster5", "thruster6") else "horizontal"
        )


async def test_a_fault_free_mission_raises_no_failsafe(shipped_config: dict[str, Any]) -> None:
    """A whole mission (seeded start 3): no failsafe, and the thruster tests were exercised."""
    counts, summary = await false_alarm_run(shipped_config, 3)
    assert summary["circuits_completed"] == summary["circuits_planned"]
    assert not counts, f"false alarms: {dict(counts)}"
    assert summary["turn_samples"] >= 10  # the horizontal test judged real turns ...
    assert summary["lowest_authority"] > 0.92  # ... all healthy (threshold yaw_authority_min)
    assert summary["highest_roll_s"] < 0.5  # the vertical test never came near roll_hold_s


@pytest.mark.parametrize("start_seed", [1, 3, 4])
async def test_the_wall_failsafe_holds_from_other_starts(
    start_seed: int, shipped_config: dict[str, Any]
) -> None:
    """The push onto the wall from other start poses: timing shifts must not mask the fault.

    The push swings the heading (up to ~22° seen), and the wall check ignores readings taken
    while the heading swings more than ``wall_turn_deg``; at 20° one start pose lost the
    failsafe to that rule, so the rule is checked on more than the table's run.
    """
    result = await run_scenario(scenario("wall_too_close"), shipped_config, start_seed=start_seed)
    assert result.passed, f"start {start_seed}: {result.detail}; events {result.events}"


def test_the_wall_scenario_runs_the_shipped_policy(shipped_config: dict[str, Any]) -> None:
    """No overrides, and its onset (and docs/failsafes.md) use config.toml's wall policy."""
    sc = scenario("wall_too_close")
    assert not sc.overrides
    shipped = SafetyConfig.model_validate(shipped_config["safety"])
    keys = [k for k in SafetyConfig.model_fields if "wall" in k]
    assert len(keys) >= 7
    assert {k: getattr(shipped, k) for k in keys} == {k: getattr(SafetyConfig(), k) for k in keys}
    assert sc.closer_than_m == shipped.min_wall_distance_m


#: The IT2 gains the fair comparison's study chose (bench/fair/tune-it2.toml, trial 10):
#: they corner with yaw efforts just past the dead band, where noise makes the effort step.
_TUNED_IT2 = {
    "behaviours.heading.controller.ge": 0.012329753823730185,
    "behaviours.heading.controller.gde": 0.8403354036726275,
    "behaviours.heading.controller.gu": 0.027656145248280153,
    "behaviours.depth.controller.ge": 0.9812108684798718,
    "behaviours.depth.controller.gde": 78.49255834075844,
    "behaviours.depth.controller.gu": 0.03379338464927648,
    "behaviours.edge.controller.ge": 2.1381946199406228,
    "behaviours.edge.controller.gde": 94.71351478866794,
    "behaviours.edge.controller.gu": 0.30179272837257487,
}


async def test_a_noisy_effort_step_near_the_dead_band_is_no_thruster_fault(
    shipped_config: dict[str, Any],
) -> None:
    """The fair comparison's false dead-thruster failsafe, replayed (issue 17).

    Tuned IT2 gains, 3x sensor noise, seed 5007: the heading command stepped the yaw effort
    from -0.08 (in the dead band) to -0.107 while the vehicle turned at 24 deg/s, the turn
    was judged against the new effort's 30 deg/s and read an authority of 0.80, and the
    median of three fell below 0.92 at 19.4 s: ``thruster_fault:horizontal`` on a healthy
    vehicle. Judged against the smallest model rate of the look-back, no sample is taken.
    """
    data = variants.apply(shipped_config, _TUNED_IT2)
    counts, summary = await false_alarm_run(data, 5007, noise=3.0, max_sim_s=60.0)
    assert not counts, f"false alarms: {dict(counts)}"
    assert summary["turn_samples"] >= 10  # the initial alignment turn was judged
    assert summary["lowest_authority"] > 0.92
