"""dataset from-recording: labelled records in the classifier's CSV schema, from MCAP."""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import math
from pathlib import Path

import pytest

from rovapp.bus import Bus
from rovapp.classifier.dataset import ANGLES_DEG, load_sonar_csv
from rovapp.clock import VirtualClock
from rovapp.errors import UsageError
from rovapp.messages import DepthReading, SonarScan, Topics
from rovapp.ops.config import RecordingConfig
from rovapp.ops.from_recording import load_label_ranges, run_from_recording
from rovapp.ops.recorder import Recorder


async def _make_recording(directory: Path) -> None:
    clock = VirtualClock(50.0)
    bus = Bus(clock)
    config = RecordingConfig(enabled=True, topics=["sensors.sonar", "sensors.depth"])
    rec = Recorder(bus, clock, config, directory, epoch_offset_s=0.0)
    ready = asyncio.Event()
    task = asyncio.create_task(rec.run(ready), name="test.recorder")
    async with asyncio.timeout(10):
        await ready.wait()
    for i in range(40):  # 10 s at 4 Hz: wall for 5 s, then a corner (forward beams short)
        t = clock.now()
        bus.publish(Topics.DEPTH, DepthReading(t, 1.0 + 0.01 * i, 111e3, 15.0, "bar30"))
        corner = i >= 20
        ranges = tuple(
            (0.4 if corner and a < 165 else 0.65 / math.cos(math.radians(180 - a)))
            for a in ANGLES_DEG
        )
        if i == 5:
            ranges = (math.nan, *ranges[1:])  # no echo on one beam: skipped
        bus.publish(Topics.SONAR, SonarScan(t, ANGLES_DEG, ranges, (1.0,) * 5))
        await clock.advance(0.25)
    task.cancel()
    with contextlib.suppress(asyncio.CancelledError):
        await task


def test_extracts_labelled_records(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    asyncio.run(_make_recording(tmp_path / "rec"))
    labels = tmp_path / "labels.txt"
    labels.write_text("# start, end, label\n0, 4.7, wall\n5.0, 10, corner  # the corner\n")
    out = tmp_path / "dive.csv"
    args = argparse.Namespace(
        recordings=sorted((tmp_path / "rec").glob("*.mcap")), labels=labels, out=out, smooth=1
    )
    assert run_from_recording(args) == 0
    data = load_sonar_csv(out)
    assert data.n_samples == 38  # 40 scans, one invalid, one (t = 4.75 s) between the ranges
    assert list(data.y).count(1) == 20
    assert data.X[0][0] == pytest.approx(0.65)
    assert data.depth_m[0] == pytest.approx(1.0)
    assert "38 records (18 wall, 20 corner)" in capsys.readouterr().out


def test_label_file_errors_name_the_line(tmp_path: Path) -> None:
    bad = tmp_path / "labels.txt"
    bad.write_text("0, 1, wall\n2, 1, corner\n")
    with pytest.raises(UsageError, match=r"labels\.txt:2: need finite start < end"):
        load_label_ranges(bad)
    bad.write_text("0, 1, door\n")
    with pytest.raises(UsageError, match="label must be wall, corner"):
        load_label_ranges(bad)
