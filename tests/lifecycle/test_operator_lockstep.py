"""The operator's lifecycle in lockstep against the emulated ArduSub (``start = "operator"``)."""

from __future__ import annotations

import pytest

from tests.lifecycle.harness import Scenario, run_operator

pytestmark = pytest.mark.slow


async def test_the_service_never_moves_the_vehicle_by_itself() -> None:
    async def script(sc: Scenario) -> None:
        await sc.at(59.0)

    sc, result = await run_operator(script, run_s=60.0)
    assert result.runner.autopilot.rc_override_frames == 0
    assert not any(s.armed for s in sc.samples)
    assert {s.state for s in sc.samples} == {"idle"}
    assert sc.samples[-1].t >= 59.0
    assert {s.phase for s in sc.samples} == {"scan"}  # the mission clock never ran


async def test_start_arms_and_the_mission_runs_then_pause_resume_stop() -> None:
    marks: dict[str, float] = {}

    async def script(sc: Scenario) -> None:
        await sc.at(5.0)
        marks["asked"] = sc.now
        answer = await sc.command("start")
        assert answer.accepted, answer.reasons
        marks["started"] = sc.now
        await sc.at(40.0)
        answer = await sc.command("pause")
        assert answer.accepted and answer.state == "paused"
        marks["paused"] = sc.now
        marks["phase_at_pause"] = sc.lifecycle.mission.status(sc.now).phase.value
        await sc.at(50.0)
        marks["phase_after_pause"] = sc.lifecycle.mission.status(sc.now).phase.value
        assert (await sc.command("resume")).accepted
        marks["resumed"] = sc.now
        await sc.at(55.0)
        assert (await sc.command("stop")).state == "idle"
        marks["stopped"] = sc.now

    sc, _ = await run_operator(script, run_s=60.0)
    before = [s for s in sc.samples if s.t < marks["asked"]]
    assert before and not any(s.armed for s in before) and before[-1].overrides == 0
    running = [s for s in sc.samples if marks["started"] + 1.0 < s.t < marks["paused"]]
    assert running and all(s.armed and s.state == "running" for s in running)
    assert any(s.phase != "scan" for s in running)  # the mission advanced
    paused = [s for s in sc.samples if marks["paused"] + 0.05 <= s.t < marks["resumed"]]
    # neutral within one output period (0.05 s) of PAUSE, and armed throughout
    assert paused and all(s.armed for s in paused)
    assert all(s.channels[2:6] == (1500, 1500, 1500, 1500) for s in paused)
    assert marks["phase_at_pause"] == marks["phase_after_pause"]  # mission clocks frozen
    after = [s for s in sc.samples if s.t > marks["stopped"] + 1.5]
    assert after and not any(s.armed for s in after)
    assert after[-1].overrides == after[0].overrides  # idle again: nothing sent
