"""The operator's lifecycle in lockstep against the emulated ArduSub (``start = "operator"``)."""

from __future__ import annotations

import asyncio
from pathlib import Path

import pytest

from rovapp.messages import Topics
from rovapp.ops.replay import read_recording
from rovapp.sim.faults import Fault, FaultInjector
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


async def test_commands_and_states_are_recorded_with_who_asked(tmp_path: Path) -> None:
    async def script(sc: Scenario) -> None:
        await sc.at(3.0)
        await sc.command("pause")  # refused in idle: recorded too
        assert (await sc.command("start")).accepted
        await sc.at(8.0)
        assert (await sc.command("stop")).accepted

    overrides = {"ops.recording.enabled": True, "ops.recording.directory": str(tmp_path)}
    await run_operator(script, run_s=10.0, overrides=overrides)
    segments = await asyncio.to_thread(lambda: sorted(tmp_path.glob("rovapp-*.mcap")))
    items = list(read_recording(segments))
    answers = [i.message for i in items if i.topic is Topics.COMMANDS]
    assert [(a.command, a.accepted, a.state, a.who) for a in answers] == [
        ("pause", False, "idle", "test"),
        ("start", True, "running", "test"),
        ("stop", True, "idle", "test"),
    ]
    assert "not allowed in state idle" in answers[0].reasons[0]
    states = [i.message.state for i in items if i.topic is Topics.LIFECYCLE]
    assert states[0] == "idle" and "running" in states and states[-1] == "idle"


async def test_abort_surfaces_with_the_behaviours_then_disarms() -> None:
    seen: dict[str, object] = {}

    async def script(sc: Scenario) -> None:
        await sc.at(3.0)
        assert (await sc.command("start")).accepted
        await sc.at(40.0)
        answer = await sc.command("abort")
        assert answer.accepted and answer.state == "aborted"
        seen["phase"] = sc.lifecycle.mission.status(sc.now).phase.value
        seen["engaged"] = sc.lifecycle.snapshot()["engaged"]

    sc, _ = await run_operator(script, run_s=120.0)
    assert seen == {"phase": "surface", "engaged": True}  # surfacing under the behaviours
    assert sc.lifecycle.state.value == "aborted" and not sc.lifecycle.snapshot()["engaged"]
    assert not sc.samples[-1].armed  # then neutral and disarm
    assert sc.samples[-1].overrides == next(s for s in sc.samples if s.t > 110.0).overrides
    assert "start" in sc.lifecycle.snapshot()["allowed"]  # a new START is possible


async def test_abort_with_disarm_reaction_disarms_at_once() -> None:
    async def script(sc: Scenario) -> None:
        await sc.at(3.0)
        assert (await sc.command("start")).accepted
        await sc.at(30.0)
        assert (await sc.command("abort")).state == "aborted"

    sc, _ = await run_operator(script, run_s=33.0, overrides={"app.abort": "disarm"})
    after = [s for s in sc.samples if s.t > 31.5]
    assert after and not any(s.armed for s in after)


async def test_a_latched_failsafe_refuses_start_until_stop() -> None:
    answers: list[object] = []
    leak = FaultInjector([Fault("leak", "autopilot", 20.0, 3.0)], seed=7)

    async def script(sc: Scenario) -> None:
        await sc.at(3.0)
        assert (await sc.command("start")).accepted
        await sc.at(30.0)
        answers.append(sc.lifecycle.state.value)
        answers.append(await sc.command("start"))
        answers.append(await sc.command("stop"))
        await sc.at(32.0)
        answers.append(await sc.command("start"))

    await run_operator(script, run_s=40.0, on_step=leak.step)
    failsafe, refused, stopped, started = answers
    assert failsafe == "failsafe"
    assert not refused.accepted and "leak" in refused.reasons[0]
    assert refused.reasons[0].endswith("STOP clears it")
    assert stopped.accepted and stopped.state == "idle"
    assert started.accepted and started.state == "running"
