"""MCAP recording: schemas Foxglove reads, rotation, bounded hand-off, topic selection."""

from __future__ import annotations

import asyncio
import json
import math
from pathlib import Path

import pytest
from mcap.reader import make_reader

from rovapp.bus import Bus
from rovapp.clock import VirtualClock
from rovapp.errors import ConfigError
from rovapp.messages import BehaviourCommand, Dof, SonarScan, Topics
from rovapp.ops.config import RecordingConfig
from rovapp.ops.recorder import Recorder, recording_directory


def _files(directory: Path, pattern: str = "rovapp-*.mcap") -> list[Path]:
    return sorted(directory.glob(pattern))


def _scan(t: float) -> SonarScan:
    return SonarScan(t, (180.0, 172.0), (0.65, math.nan), (0.9, 0.0))


async def _record(rec: Recorder, clock: VirtualClock, bus: Bus, steps: int) -> None:
    ready = asyncio.Event()
    task = asyncio.create_task(rec.run(ready), name="test.recorder")
    async with asyncio.timeout(10):  # the directory is created on a worker thread
        await ready.wait()
    await clock.advance(0.0)
    for i in range(steps):
        bus.publish(Topics.SONAR, _scan(clock.now()))
        cmd = BehaviourCommand(clock.now(), "heading", {Dof.YAW: 0.1 * (i % 3)})
        bus.publish(Topics.BEHAVIOUR, cmd)
        await clock.advance(0.1)
    task.cancel()
    with pytest.raises(asyncio.CancelledError):
        await task


async def test_records_selected_topics_with_json_schemas(tmp_path: Path) -> None:
    clock = VirtualClock(100.0)
    bus = Bus(clock)
    config = RecordingConfig(enabled=True, topics=["sensors.sonar", "behaviours.*"])
    rec = Recorder(bus, clock, config, tmp_path, epoch_offset_s=1.7e9)
    await _record(rec, clock, bus, 10)
    files = _files(tmp_path)
    assert len(files) == 1 and not _files(tmp_path, "*.part")
    with files[0].open("rb") as fh:
        reader = make_reader(fh)
        summary = reader.get_summary()
        assert summary is not None
        schemas = {s.name: (s.encoding, json.loads(s.data)) for s in summary.schemas.values()}
        assert set(schemas) == {"rovapp.SonarScan", "rovapp.BehaviourCommand"}
        enc, schema = schemas["rovapp.SonarScan"]
        assert enc == "jsonschema" and schema["properties"]["ranges_m"]["type"] == "array"
        assert {c.message_encoding for c in summary.channels.values()} == {"json"}
        metadata = {m.name: m.metadata for m in reader.iter_metadata()}
        assert metadata["rovapp"]["clock_offset_ns"] == str(round(1.7e9 * 1e9))
    with files[0].open("rb") as fh:
        msgs = [(ch.topic, m, json.loads(m.data)) for _, ch, m in make_reader(fh).iter_messages()]
    assert len(msgs) == 20
    sonar = [(m, d) for topic, m, d in msgs if topic == "sensors.sonar"]
    first, data = sonar[0]
    assert data["ranges_m"] == [0.65, None]  # NaN (no return) is null in JSON
    assert first.publish_time == round(100.0 * 1e9)  # the app clock, for replay
    assert first.log_time == first.publish_time + round(1.7e9 * 1e9)  # wall time, for Foxglove
    assert [d["stamp"] for _, d in sonar] == pytest.approx([100.0 + 0.1 * i for i in range(10)])
    assert rec.stats().written == 20 and rec.stats().dropped == 0


async def test_rotates_by_time_and_prunes_oldest(tmp_path: Path) -> None:
    clock = VirtualClock()
    bus = Bus(clock)
    config = RecordingConfig(
        enabled=True, topics=["sensors.sonar"], segment_s=0.5, compression="none"
    )
    rec = Recorder(bus, clock, config, tmp_path, epoch_offset_s=0.0)
    await _record(rec, clock, bus, 20)  # 2 s of data → 4 segments
    assert len(rec.stats().segments) == 4
    assert len(_files(tmp_path)) == 4
    total = 0
    for path in _files(tmp_path):
        with path.open("rb") as fh:
            total += sum(1 for _ in make_reader(fh).iter_messages())
    assert total == 20
    keep = RecordingConfig(enabled=True, topics=["sensors.sonar"], segment_s=0.5, keep_mb=1e-6)
    rec2 = Recorder(bus, clock, keep, tmp_path, epoch_offset_s=0.0)
    await _record(rec2, clock, bus, 3)
    assert len(_files(tmp_path)) == 1  # only the newest is kept


async def test_handoff_is_bounded_and_drops_are_counted(tmp_path: Path) -> None:
    clock = VirtualClock()
    bus = Bus(clock)
    config = RecordingConfig(enabled=True, topics=["sensors.sonar"], buffer=16)
    rec = Recorder(bus, clock, config, tmp_path, epoch_offset_s=0.0)
    # The writer is not running: the hand-off fills up and the excess is dropped, not waited for.
    for _ in range(40):
        rec._offer(Topics.SONAR, _scan(0.0))
    assert rec.stats().dropped == 24 and rec.stats().received == 40


def test_unknown_exact_topic_is_a_config_error(tmp_path: Path) -> None:
    clock = VirtualClock()
    with pytest.raises(ConfigError, match=r"unknown topic 'sensors\.sonr'"):
        Recorder(Bus(clock), clock, RecordingConfig(topics=["sensors.sonr"]), tmp_path)


def test_recording_directory_defaults() -> None:
    assert recording_directory("", {"STATE_DIRECTORY": "/var/lib/rovapp"}) == Path(
        "/var/lib/rovapp/recordings"
    )
    assert recording_directory("", {}) == Path("recordings")
    assert recording_directory("/data/rec", {"STATE_DIRECTORY": "/x"}) == Path("/data/rec")
