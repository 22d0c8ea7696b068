"""The pilot takes over in lockstep: joystick, mode change, disarm; and restarts stay idle.

The pilot is a second GCS on the emulated ArduSub (:class:`rovapp.sim.pilot.ScriptedPilot`):
MANUAL_CONTROL at 25 Hz from sysid 255, as QGroundControl and Cockpit send it. The takeover
time is from the pilot's first off-centre MANUAL_CONTROL to rovapp's last frame that carried a
command (``OutputStage.last_drive_at``; the same virtual clock).
"""

from __future__ import annotations

import pytest

from rovapp.sim.faults import Fault, FaultInjector
from rovapp.sim.pilot import ScriptedPilot
from tests.lifecycle.harness import Scenario, run_operator

pytestmark = pytest.mark.slow

_PILOT_CH5 = 1500 + round(0.4 * 0.5 * 800)  # x = 800 at ArduSub's default joystick gain 0.5
_TAKEOVER_BOUND_S = 0.3


async def _start(sc: Scenario, at: float = 3.0) -> None:
    await sc.at(at)
    answer = await sc.command("start")
    assert answer.accepted, answer.reasons


async def _pilot_took_over(sc: Scenario) -> ScriptedPilot:
    """START, then at 15 s the pilot pushes forward; by 17 s rovapp has yielded."""
    pilot = sc.add_pilot()
    await _start(sc)
    await sc.at(15.0)
    pilot.hold_sticks(x=800)
    await sc.at(17.0)
    assert sc.lifecycle.state.value == "pilot"
    return pilot


@pytest.mark.parametrize("seed", [1, 2, 3])
async def test_joystick_input_makes_rovapp_yield_within_the_bound(seed: int) -> None:
    marks: dict[str, float] = {}

    async def script(sc: Scenario) -> None:
        pilot = sc.add_pilot()
        await _start(sc)
        await sc.at(20.0 + 0.013 * seed)  # mid-mission, off the control grid
        pilot.hold_sticks(x=800)
        await sc.at(26.0)
        marks["first_input"] = pilot.first_input or 0.0
        # the last frame that carried a command (the yield's neutral frame does not)
        marks["last_drive"] = sc.lifecycle.output.last_drive_at or 0.0
        marks["frames_at_26"] = sc.runner.autopilot.rc_override_frames

    sc, result = await run_operator(script, seed=seed, run_s=30.0)
    ctl = sc.lifecycle
    assert ctl.state.value == "pilot" and ctl.pilot.startswith("rc_channels ch5=")
    # rovapp's last driving frame may even precede the input's first frame: once a pilot
    # sample shows in RC_CHANNELS rovapp holds its frames back (0 s after the input then)
    took = max(0.0, marks["last_drive"] - marks["first_input"])
    yielded = ctl.takeovers[0][0] - marks["first_input"]
    print(f"seed {seed}: last driving frame {took:.3f} s, yield {yielded:.3f} s after the input")
    assert took <= _TAKEOVER_BOUND_S
    assert 0.0 < yielded <= 0.5
    # then the vehicle moves only with the pilot's input: ch5 is the pilot's, rovapp silent
    later = [s for s in sc.samples if marks["first_input"] + 0.5 < s.t < 26.0]
    assert later and all(s.channels[4] == _PILOT_CH5 for s in later)
    assert all(s.armed for s in later)  # no disarm, no mode change: the pilot has it
    assert {s.mode for s in later} == {2}  # ALT_HOLD, as rovapp left it
    assert result.runner.autopilot.rc_override_frames == marks["frames_at_26"]


async def test_a_centred_joystick_is_a_takeover_too_two_writers_would_fight() -> None:
    async def script(sc: Scenario) -> None:
        pilot = sc.add_pilot()
        await _start(sc)
        await sc.at(15.0)
        pilot.hold_sticks()  # a connected joystick at rest: neutral MANUAL_CONTROL at 25 Hz
        await sc.at(25.0)

    sc, result = await run_operator(script, run_s=26.0)
    ctl = sc.lifecycle
    assert ctl.state.value == "pilot" and "centred" in ctl.pilot
    assert ctl.watch.neutral_interference > 0
    tail = [s for s in sc.samples if 16.0 < s.t < 25.0]
    assert tail and all(s.armed for s in tail)  # the pilot's (no thruster false alarm)
    safety = next(s for s in result.app.parts.control if s.name == "safety")
    assert not [e for e in safety.events if e.fault == "thruster_fault"]


async def test_a_mode_change_by_the_pilot_is_a_takeover_still_armed() -> None:
    async def script(sc: Scenario) -> None:
        pilot = sc.add_pilot()
        await _start(sc)
        await sc.at(15.0)
        pilot.set_mode("MANUAL")  # a mode button on the GCS
        await sc.at(16.0)
        # then the sticks: without any input after rovapp yields, ArduSub's FS_PILOT_INPUT
        # would disarm 3 s after rovapp's last frame (as the real firmware does on a vehicle)
        pilot.hold_sticks()
        await sc.at(20.0)

    sc, result = await run_operator(script, run_s=21.0)
    ctl = sc.lifecycle
    assert ctl.state.value == "pilot" and ctl.pilot.startswith("mode MANUAL")
    tail = [s for s in sc.samples if s.t > 17.0]
    assert tail and all(s.armed and s.mode == 19 for s in tail)
    assert tail[0].overrides == tail[-1].overrides  # nothing sent after the yield
    safety = next(s for s in result.app.parts.control if s.name == "safety")
    assert "autopilot_reset" not in {e.fault for e in safety.events}


async def test_a_disarm_by_the_pilot_goes_idle_and_never_rearms() -> None:
    async def script(sc: Scenario) -> None:
        pilot = sc.add_pilot()
        await _start(sc)
        await sc.at(15.0)
        pilot.disarm()
        await sc.at(40.0)

    sc, result = await run_operator(script, run_s=41.0)
    assert sc.lifecycle.state.value == "idle"
    assert "disarmed by the pilot" in sc.lifecycle.reason
    tail = [s for s in sc.samples if s.t > 17.0]
    assert tail and not any(s.armed for s in tail)
    assert tail[0].overrides == tail[-1].overrides
    safety = next(s for s in result.app.parts.control if s.name == "safety")
    assert not safety.events or "autopilot_reset" not in {e.fault for e in safety.events}


async def test_resume_after_the_pilot_takes_the_vehicle_back() -> None:
    async def script(sc: Scenario) -> None:
        pilot = await _pilot_took_over(sc)
        pilot.release_sticks()
        await sc.at(18.0)
        answer = await sc.command("resume")
        assert answer.accepted, answer.reasons
        await sc.at(25.0)

    sc, _ = await run_operator(script, run_s=26.0)
    assert sc.lifecycle.state.value == "running"
    resumed = [s for s in sc.samples if s.t > 19.0]
    assert resumed[-1].overrides > resumed[0].overrides  # rovapp drives again


async def test_start_is_refused_with_a_stale_sensor_and_says_which() -> None:
    answers = []
    injector = FaultInjector([Fault("mute", "ping1d", 2.0, 30.0)], seed=7)

    async def script(sc: Scenario) -> None:
        await sc.at(6.0)
        answers.append(await sc.command("start"))

    sc, result = await run_operator(script, run_s=8.0, on_step=injector.step)
    (answer,) = answers
    assert not answer.accepted and answer.state == "idle"
    assert any(r.startswith("sensor ping1d: sensor_stale") for r in answer.reasons), answer
    assert result.runner.autopilot.rc_override_frames == 0
    assert not any(s.armed for s in sc.samples)


async def test_a_restart_after_a_link_loss_comes_back_idle_never_armed() -> None:
    injector = FaultInjector([Fault("link_down", "mavlink", 10.0, 6.0)], seed=7)

    async def script(sc: Scenario) -> None:
        await _start(sc)

    sc, result = await run_operator(script, run_s=45.0, on_step=injector.step, restart_s=2.0)
    assert result.exits and result.exits[0][1] == 1  # the link loss ended the first run
    # an expected failure: its cause as the exit reason (one log line, no traceback)
    assert result.exits[0][2] == "autopilot HEARTBEAT lost; sent neutral and disarm"
    restarted = result.exits[0][0]
    after = [s for s in sc.samples if s.t > restarted + 3.0]
    assert after and not any(s.armed for s in after)
    assert after[0].overrides == after[-1].overrides  # the fresh service sent nothing
    assert sc.lifecycle.state.value == "idle"


async def test_stop_while_the_pilot_drives_disarms_without_touching_the_channels() -> None:
    frames: dict[str, int] = {}

    async def script(sc: Scenario) -> None:
        await _pilot_took_over(sc)
        frames["before"] = sc.runner.autopilot.rc_override_frames
        answer = await sc.command("stop")  # the operator's explicit order
        assert answer.accepted and answer.state == "idle"
        frames["after"] = sc.runner.autopilot.rc_override_frames

    sc, _ = await run_operator(script, run_s=20.0)
    assert frames["after"] == frames["before"]  # no neutral holding the pilot's channels
    assert not sc.samples[-1].armed
