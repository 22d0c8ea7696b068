"""Record a lockstep run (simulator + navigation stack) to MCAP, replay it: same decisions."""

from __future__ import annotations

import argparse
import asyncio
import json
from pathlib import Path

import pytest

from rovapp.bus import Bus
from rovapp.clock import VirtualClock
from rovapp.config import DEFAULT_CONTROL_TRIGGER, parse_config
from rovapp.control import ControlLoop, NavigationConfig
from rovapp.messages import ArbiterDebug, Topics
from rovapp.ops.config import RecordingConfig
from rovapp.ops.recorder import Recorder
from rovapp.ops.replay import compare_decisions, read_recording, replay_decisions
from rovapp.sim.config import StartPose
from tests.navigation.lockstep import Autopilot, SimSensors, build

DURATION_S = 15.0
BEHAVIOURS: dict[str, dict[str, object]] = {
    "heading": {},
    "depth": {},
    "edge": {},
    "cruise": {},
    "contour": {},
}

pytestmark = pytest.mark.slow


async def _record_lockstep(directory: Path) -> list[ArbiterDebug]:
    sim, bus, clock, loop = build(StartPose(x_m=1.25, y_m=0.8, depth_m=0.5), seed=3)
    config = RecordingConfig(enabled=True, topics=["sensors.*", "arbiter.*", "behaviours.*"])
    recorder = Recorder(bus, clock, config, directory, epoch_offset_s=0.0)
    live: list[ArbiterDebug] = []
    debug = bus.queue(Topics.ARBITER_DEBUG, "test", maxsize=100_000)
    rec_ready, loop_ready = asyncio.Event(), asyncio.Event()
    rec_task = asyncio.create_task(recorder.run(rec_ready), name="test.recorder")
    loop_task = asyncio.create_task(loop.run(loop_ready), name="test.control")
    async with asyncio.timeout(30):  # model loading runs on a thread: wait, do not race it
        await asyncio.gather(rec_ready.wait(), loop_ready.wait())
    sensors, autopilot = SimSensors(sim, bus), Autopilot(sim)
    fused = bus.latest(Topics.FUSED, "sim")
    while clock.now() < DURATION_S:
        sensors.publish_due(clock.now())
        autopilot.apply(fused.peek(), sim.physics_dt)
        sim.step(1)
        await clock.advance(sim.physics_dt)
    loop_task.cancel()
    await asyncio.gather(loop_task, return_exceptions=True)
    rec_task.cancel()
    await asyncio.gather(rec_task, return_exceptions=True)
    while (d := debug.poll()) is not None:
        live.append(d)
    assert recorder.stats().dropped == 0 and recorder.stats().errors == 0
    return live


def _segments(directory: Path) -> list[Path]:
    return sorted(directory.glob("rovapp-*.mcap"))


def _fresh_loop(navigation: NavigationConfig) -> tuple[ControlLoop, Bus, VirtualClock]:
    clock = VirtualClock()
    bus = Bus(clock)
    loaded = parse_config({"behaviours": BEHAVIOURS}, "<replay>")
    loop = ControlLoop.from_config(
        navigation, loaded.behaviours, bus=bus, clock=clock, trigger=DEFAULT_CONTROL_TRIGGER
    )
    return loop, bus, clock


async def test_replay_reproduces_the_recorded_arbiter_decisions(tmp_path: Path) -> None:
    live = await _record_lockstep(tmp_path)
    segments = _segments(tmp_path)
    items = list(read_recording(segments))
    recorded = [i.message for i in items if i.topic is Topics.ARBITER_DEBUG]
    assert recorded == live  # the file holds exactly what the loop decided

    loop, bus, clock = _fresh_loop(NavigationConfig())
    replayed = await replay_decisions(items, loop, bus, clock)
    # The replay stops at the last fed message; compare every cycle both runs reached.
    n = len(replayed)
    assert n >= 0.9 * len(recorded) > 50
    assert replayed == recorded[:n]
    assert compare_decisions(recorded, replayed) is None
    # ... and the run exercised the arbiter: activations changed many times.
    assert len({tuple(sorted(d.activations.items())) for d in recorded}) > 5

    # The same inputs through another config give other decisions, and the comparison says where.
    other = NavigationConfig.model_validate({"arbiter": {"t_norm": "min"}})
    loop, bus, clock = _fresh_loop(other)
    changed = await replay_decisions(items, loop, bus, clock)
    divergence = compare_decisions(recorded, changed)
    assert divergence is not None
    assert divergence.fields and all(f != "stamp" for f in divergence.fields)


def test_replay_command_reports_identical_then_a_divergence(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from rovapp.commands import replay

    asyncio.run(_record_lockstep(tmp_path / "rec"))
    same = tmp_path / "same.toml"
    same.write_text("".join(f"[behaviours.{name}]\n" for name in BEHAVIOURS))
    args = argparse.Namespace(
        recordings=_segments(tmp_path / "rec"), files=[str(same)], json=True, expect_identical=True
    )
    assert replay.run(args) == 0
    out = capsys.readouterr().out
    result = json.loads(out[out.index("{\n") :])  # after any log lines (structlog unconfigured)
    assert result["identical"] and result["compared"] > 250

    slower = tmp_path / "slower.toml"
    slower.write_text("[app]\ncontrol_rate_hz = 10.0\n" + same.read_text())
    args.files, args.json = [str(slower)], False
    assert replay.run(args) == 1
    assert "cycles differ; first at cycle" in capsys.readouterr().out
