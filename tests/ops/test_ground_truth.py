"""Simulator ground truth: on the bus, in the recording, as labels, and on to a trained model.

The emulated ArduSub sends DEBUG_VECT ``GT_NED`` / ``GT_WALL`` (sim only); the vehicle link
turns each pair into a ``SimTruth`` on ``Topics.GROUND_TRUTH``, the recorder records it, and
``rovapp dataset from-recording --labels ground-truth`` labels the recorded sonar scans with it.
"""

from __future__ import annotations

import argparse
import asyncio
import bisect
import json
import math
import os
import signal
import socket
import subprocess
import sys
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from rovapp.app import App
from rovapp.bench.stack import free_port
from rovapp.bus import Bus
from rovapp.classifier.dataset import ANGLES_DEG, load_sonar_csv, metadata_path
from rovapp.classifier.evaluation import cross_validate_models, make_estimator
from rovapp.cli import main
from rovapp.clock import VirtualClock
from rovapp.config import parse_config
from rovapp.demo import variants
from rovapp.demo.lockstep import DemoResult, run_lockstep
from rovapp.errors import UsageError
from rovapp.messages import SimTruth, SonarScan, Topics
from rovapp.mission import MISSION_STATUS
from rovapp.ops.from_recording import TruthLabels, extract_records, run_from_recording
from rovapp.ops.replay import RecordedMessage, read_recording
from rovapp.vehicle import VehicleConfig, VehicleLink
from rovapp.vehicle.transports import memory_pair
from tests.helpers import SIM_MAIN

ROOT = Path(__file__).resolve().parents[2]
SIM_S = 90.0  # the lockstep run: long enough for several corners from seed 1's start


def _frame(msg: Any) -> bytes:
    return bytes(msg.pack(mavlink.MAVLink(None, 1, 1)))


async def test_link_publishes_one_truth_per_gt_pair_and_ignores_other_debug_vectors() -> None:
    clock = VirtualClock()
    bus = Bus(clock)
    app_end, vehicle_end = memory_pair()
    truths = bus.queue(Topics.GROUND_TRUTH, "test", maxsize=16)
    async with VehicleLink(VehicleConfig(), bus, clock, transport=app_end):
        await vehicle_end.send(
            _frame(mavlink.MAVLink_debug_vect_message(b"GT_NED", 2_500_000, 1.0, 2.0, 0.5))
        )
        await vehicle_end.send(
            _frame(mavlink.MAVLink_debug_vect_message(b"GT_WALL", 2_500_000, 3.0, 1.0, 0.62))
        )
        # A real vehicle's own DEBUG_VECT (a Lua script, say) is not truth.
        await vehicle_end.send(
            _frame(mavlink.MAVLink_debug_vect_message(b"VIBE", 2_600_000, 1.0, 1.0, 1.0))
        )
        # GT_WALL without its GT_NED: the position is unknown, the label still counts.
        await vehicle_end.send(
            _frame(mavlink.MAVLink_debug_vect_message(b"GT_WALL", 2_700_000, 4.0, 0.0, 0.7))
        )
        await clock.advance(0.05)
    first, second = truths.poll(), truths.poll()
    assert truths.poll() is None
    assert first is not None and second is not None
    assert (first.sim_time_s, first.label, first.followed_wall) == (2.5, 1, 3)
    assert first.wall_distance_m == pytest.approx(0.62)
    assert first.position_m == (1.0, 2.0, 0.5)
    assert (second.label, second.followed_wall) == (0, 4)
    assert all(math.isnan(v) for v in second.position_m)


def _truth(t: float, label: int) -> RecordedMessage:
    nan = math.nan
    return RecordedMessage(t, Topics.GROUND_TRUTH, SimTruth(t, t, label, 1, 0.65, (nan,) * 3))


def _scan(t: float) -> RecordedMessage:
    ranges = tuple(0.65 / math.cos(math.radians(180 - a)) for a in ANGLES_DEG)
    return RecordedMessage(t, Topics.SONAR, SonarScan(t, ANGLES_DEG, ranges, (1.0,) * 5))


def test_truth_labels_take_the_latest_truth_before_the_scan_within_the_gap() -> None:
    from rovapp.messages import DepthReading

    depth = RecordedMessage(0.0, Topics.DEPTH, DepthReading(0.0, 1.0, 111e3, 15.0, "bar30"))
    items = [
        depth,
        _scan(0.05),  # before any truth: skipped
        _truth(0.1, 0),
        _scan(0.15),  # truth 0.05 s old: wall
        _truth(0.2, 1),
        _scan(0.2),  # truth at the same instant counts: corner
        _scan(0.44),  # 0.24 s after the last truth: still within 0.25 s
        _scan(0.46),  # 0.26 s: too old, skipped
        _truth(0.47, 1),
        _truth(0.5, 0),
        _scan(0.49),  # recorded after the 0.5 s truth but stamped before it: the 0.47 s one
    ]
    records = extract_records(items, TruthLabels(0.25), ANGLES_DEG)
    assert records.labels == [0, 1, 1, 1]
    assert records.skipped_unlabelled == 2
    assert records.truth_seen == 4
    with pytest.raises(UsageError, match="--max-gap must be a positive"):
        TruthLabels(0.0)


def test_ground_truth_asked_of_a_recording_without_it_is_a_usage_error(tmp_path: Path) -> None:
    from tests.ops.test_from_recording import _make_recording

    asyncio.run(_make_recording(tmp_path / "rec"))
    segments = sorted((tmp_path / "rec").glob("*.mcap"))
    args = argparse.Namespace(
        recordings=segments, labels="ground-truth", out=tmp_path / "x.csv", smooth=1, max_gap=0.25
    )
    with pytest.raises(UsageError, match=r"no ground truth recorded \(topic sim\.truth\)"):
        run_from_recording(args)
    argv = ["dataset", "from-recording", *map(str, segments), "--labels", "ground-truth"]
    assert main([*argv, "--out", str(tmp_path / "x.csv")]) == 2
    assert not (tmp_path / "x.csv").exists()


# -- a lockstep dive, recorded, labelled from its truth, trained on --------------------------------


def _lockstep_config(directory: Path) -> Any:
    data = tomllib.loads((ROOT / "config.toml").read_text(encoding="utf-8"))
    overrides = variants.start_overrides(1, data) | {
        "ops.recording.enabled": True,
        "ops.recording.directory": str(directory),
        "app.log_level": "warning",
    }
    return parse_config(variants.apply(data, overrides), "config.toml")


@dataclass
class Dive:
    """A recorded lockstep run, and who read the truth topic while it ran."""

    result: DemoResult
    segments: list[Path]
    truth_readers: set[str]


@pytest.fixture(scope="module")
def dive(tmp_path_factory: pytest.TempPathFactory) -> Dive:
    directory = tmp_path_factory.mktemp("dive")
    readers: set[str] = set()

    def on_step(_t: float, _runner: object, app: App) -> None:
        readers.update(s.name for s in app.bus.stats(Topics.GROUND_TRUTH).subscribers)

    config = _lockstep_config(directory)
    result = asyncio.run(run_lockstep(config, max_sim_s=SIM_S, on_step=on_step))
    return Dive(result, sorted(directory.glob("rovapp-*.mcap")), readers)


@pytest.mark.slow
def test_lockstep_truth_is_recorded_and_only_the_recorder_reads_it(dive: Dive) -> None:
    items = read_recording(dive.segments)
    truths = [i.message for i in items if i.topic is Topics.GROUND_TRUTH]
    assert len(truths) >= 9 * SIM_S  # 10 Hz, the default DEBUG_VECT rate of the emulator
    assert {t.label for t in truths} == {0, 1}
    assert all(1 <= t.followed_wall <= 4 and math.isfinite(t.position_m[0]) for t in truths)
    # Evaluation data must never steer: nothing but the recorder subscribes to it.
    assert dive.truth_readers == {"ops.recorder"}
    # The mission's own topics are recorded too (progress next to the truth).
    mission = [
        i.message
        for i in read_recording(dive.segments, (MISSION_STATUS,))
        if i.topic is MISSION_STATUS
    ]
    assert len(mission) > 10 * SIM_S and mission[-1].circuits_planned == 4


@pytest.mark.slow
def test_from_recording_with_ground_truth_to_a_model_that_beats_the_majority(
    dive: Dive, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    result, segments = dive.result, dive.segments
    out = tmp_path / "dive.csv"
    argv = ["dataset", "from-recording", *map(str, segments), "--labels", "ground-truth"]
    assert main([*argv, "--out", str(out)]) == 0
    data = load_sonar_csv(out)
    y = np.asarray(data.y)
    assert set(y.tolist()) == {0, 1}

    # The count: every recorded scan with all five ranges and a truth at most 0.25 s before it.
    items = list(read_recording(segments))
    start = items[0].time
    truth_stamps = [i.message.stamp for i in items if i.topic is Topics.GROUND_TRUTH]
    scans = [i.message for i in items if i.topic is Topics.SONAR]
    expected = []
    for scan in scans:
        k = bisect.bisect_right(truth_stamps, scan.stamp)
        valid = all(math.isfinite(r) for r in scan.ranges_m)
        if valid and k > 0 and scan.stamp - truth_stamps[k - 1] <= 0.25:
            expected.append(scan.stamp)
    assert data.n_samples == len(expected) > 0.9 * len(scans) > 300
    meta = json.loads(metadata_path(out).read_text())
    assert meta["labels"] == "ground-truth" and meta["truth_messages"] == len(truth_stamps)
    printed = capsys.readouterr().out
    assert (
        f"{data.n_samples} records ({int((y == 0).sum())} wall, {int(y.sum())} corner)" in printed
    )

    # The labels are the simulator's own: the demo's trace sampled sim.truth() at 10 Hz.
    samples = result.trace.samples
    sample_t = [s.t for s in samples]
    agree = 0
    for t_rel, label in zip(data.provenance["t_s"], y, strict=True):
        k = bisect.bisect_right(sample_t, float(t_rel) + start + 1e-9) - 1
        agree += int(samples[k].truth_label == label)
    assert agree / data.n_samples >= 0.98
    # ... and the ranges say so: in a corner the most forward beam (148°) meets the next wall,
    # so relative to the perpendicular beam it is shorter than beside a plain wall.
    ratio = data.X[:, -1] / data.X[:, 0]
    assert ratio[y == 1].mean() < ratio[y == 0].mean()

    # The path from a dive to a model: the paper's FIT2-FELM, out-of-fold, beats the majority.
    cv = cross_validate_models([("fit2felm", make_estimator("fit2felm"))], data.X, y, folds=5)
    majority = max(float(y.mean()), 1.0 - float(y.mean()))
    assert cv.rows[0].test_acc > majority + 0.05, (cv.rows[0], majority)
    model = tmp_path / "dive-fit2felm.json"
    assert main(["train", "--data", str(out), "--model", "fit2felm", "--out", str(model)]) == 0
    assert json.loads(model.read_text())["training"]["n_samples"] == data.n_samples


# -- `rovapp run` against `rovapp sim` over UDP ---------------------------------------------------


@pytest.mark.slow
def test_run_against_sim_over_udp_records_the_truth(tmp_path: Path) -> None:
    mav_out = free_port(socket.SOCK_DGRAM)
    ping1d, ping360 = free_port(socket.SOCK_DGRAM), free_port(socket.SOCK_DGRAM)
    (tmp_path / "sim.toml").write_text(
        "[sim.endpoints]\n"
        f"mavlink_udp_port = {free_port(socket.SOCK_DGRAM)}\n"
        f'mavlink_udp_out = ["127.0.0.1:{mav_out}"]\n'
        f"mavlink_tcp_port = {free_port(socket.SOCK_STREAM)}\n"
        f"ping1d_port = {ping1d}\nping360_port = {ping360}\n"
    )
    (tmp_path / "run.toml").write_text(
        '[app]\nlog_format = "json"\nready_timeout_s = 30.0\n'
        f'[vehicle]\nconnection = "udpin:127.0.0.1:{mav_out}"\n'
        f'[sensors.ping1d]\nconnect = "udp:127.0.0.1:{ping1d}"\n'
        f'[sensors.ping360]\nconnect = "udp:127.0.0.1:{ping360}"\n'
        "[ops.status]\nenabled = false\n"
        f'[ops.recording]\nenabled = true\ndirectory = "{tmp_path / "rec"}"\n'
    )
    notify = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    notify.bind(str(tmp_path / "notify.sock"))
    notify.settimeout(60)
    # WatchdogSec=2s: a ping every second of control cycles, the clock this test waits on
    env = {**os.environ, "NOTIFY_SOCKET": str(tmp_path / "notify.sock"), "WATCHDOG_USEC": "2000000"}
    sim = subprocess.Popen(
        [sys.executable, "-c", SIM_MAIN, str(tmp_path / "sim.toml")],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    app = subprocess.Popen(
        [sys.executable, "-m", "rovapp", "run", "--config", str(tmp_path / "run.toml")],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        while b"READY=1" not in notify.recv(65536):  # bounded by the socket timeout
            pass
        # The link is ready at the autopilot's first HEARTBEAT (nothing from it is parsed
        # before: the udpin peer lock); two watchdog pings later ~1 s of truth is recorded.
        pings = 0
        while pings < 2:
            pings += notify.recv(65536).count(b"WATCHDOG=1")
        app.send_signal(signal.SIGTERM)
        assert app.wait(timeout=30) == 0
    finally:
        notify.close()
        for proc in (app, sim):
            if proc.poll() is None:
                proc.send_signal(signal.SIGTERM)
            try:
                proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
    items = list(read_recording(sorted((tmp_path / "rec").glob("rovapp-*.mcap"))))
    truths = [i.message for i in items if i.topic is Topics.GROUND_TRUTH]
    # At least ~1 s of the simulator's 10 Hz truth.
    assert len(truths) >= 5
    assert all(t.label in (0, 1) and 1 <= t.followed_wall <= 4 for t in truths)
    assert truths == sorted(truths, key=lambda t: t.sim_time_s)
