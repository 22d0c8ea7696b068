"""The wall-clock false-alarm harness: arguments, rows, the journal and recording, cleanup.

The sweep itself (real processes for minutes) is a script, not CI: `python -m
rovapp.demo.loaded_false_alarms --seeds 0-5` (docs/failsafes.md, "under CPU load").
"""

from __future__ import annotations

import json
import math
import os
import signal
import socket
import subprocess
import sys
from pathlib import Path

import pytest

from rovapp.bench.stack import bench_config
from rovapp.config import load_config
from rovapp.demo import load_rows as rows
from rovapp.demo import loaded_false_alarms as lfa
from rovapp.demo import service_watch as watch
from rovapp.demo.children import Children, Pauser
from rovapp.demo.run_journal import (
    ArrivalJitter,
    JournalFailsafe,
    ThrusterMargins,
    WallEpisode,
    WallTruth,
    arrival_jitter,
    journal_events,
    journal_failsafes,
    replay_thrusters,
    run_started_at,
    wall_truth,
)
from rovapp.messages import (
    FailsafeEvent,
    LifecycleStatus,
    MavlinkTelemetry,
    RangeReading,
    SimTruth,
    ThrusterCheck,
    Topics,
)
from rovapp.ops.replay import RecordedMessage
from rovapp.safety.config import ThrusterWatchConfig
from rovapp.safety.thrusters import ThrusterWatch
from rovapp.testing.processes import FakeProcesses
from tests.faults.test_thrusters import attitude, servo

C = ThrusterWatchConfig()


# -- arguments --------------------------------------------------------------------------------
def test_arguments_default_to_one_busy_loop_per_core_and_one_circuit_per_depth() -> None:
    args = lfa.parse_args(["--seeds", "0-5"])
    assert args.seeds == [0, 1, 2, 3, 4, 5]
    assert args.load == len(os.sched_getaffinity(0))
    assert args.circuits == 1
    assert args.config == Path("config.toml")
    assert not args.no_recording
    args = lfa.parse_args(["--seeds", "1,4", "--load", "0", "--circuits", "2"])
    assert (args.seeds, args.load, args.circuits) == ([1, 4], 0, 2)


@pytest.mark.parametrize(
    "argv",
    [[], ["--seeds", "x"], ["--seeds", "0", "--load", "-1"], ["--seeds", "0", "--circuits", "0"]],
)
def test_bad_arguments_exit_2(argv: list[str], capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        lfa.parse_args(argv)
    assert exc.value.code == 2
    assert "usage:" in capsys.readouterr().err


def test_a_bad_config_names_file_and_key_and_exits_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text("[mission]\ncircuits_per_depth = 0\n", encoding="utf-8")
    assert lfa.main(["--seeds", "0", "--config", str(bad)]) == 2
    err = capsys.readouterr().err
    assert str(bad) in err and "circuits_per_depth" in err and "Traceback" not in err


# -- rows -------------------------------------------------------------------------------------
def _cells(line: str) -> list[str]:
    return [c.strip() for c in line.strip().strip("|").split("|")]


def test_a_row_has_every_column_of_the_header() -> None:
    r = rows.RunResult(
        3,
        2,
        result="failsafe thruster_fault:horizontal (yaw authority 0.87 of nominal)",
        wall_s=201.26,
        circuits="1/2",
        failsafes=[
            JournalFailsafe("wall_too_close", "port", "pause_hold", "0.41 m"),
            JournalFailsafe("thruster_fault", "horizontal", "disarm", "yaw authority 0.87"),
            JournalFailsafe("wall_too_close", "port", "pause_hold", "0.40 m"),
        ],
        margins=ThrusterMargins(
            ThrusterCheck(14, 0.8712, 0.25), ("horizontal", "yaw authority 0.87")
        ),
        jitter=ArrivalJitter(2000, 1.24, 38.9, 212.0, 0.31, 512.0),
        watchdog_gap_s=2.61,
        load_cpu=[0.81, 0.79],
        app_cpu=0.2,
        sim_cpu=0.3,
        host_busy=0.996,
        walls=WallTruth(3000, (WallEpisode(50.0, "0.41 m", 1.5, 0.3949, 0.43),)),
    )
    header = _cells(rows.HEADER.splitlines()[0])
    assert _cells(rows.format_row(r)) == [
        "3",
        "2",
        "failsafe thruster_fault:horizontal (yaw authority 0.87 of nominal)",
        "201.3",
        "1/2",
        "thruster_fault 1, wall_too_close 2",
        "14",
        "0.871",
        "0.25",
        "1.2/38.9/212",
        "512",
        "2.6",
        "0.81+0.79 / 0.20 / 0.30",
        "100 %",
        "0.39",
    ]
    assert len(header) == len(_cells(rows.format_row(r)))
    assert r.raised and not r.completed


def test_a_run_that_never_started_still_makes_a_row() -> None:
    r = rows.RunResult(0, 0, result="error: app exited 2 | see app.log")
    cells = _cells(rows.format_row(r))
    assert cells[2] == "error: app exited 2 / see app.log"  # a '|' would split the cell
    assert cells[5:11] == ["none", "-", "-", "-", "-", "-"]
    assert cells[12:] == ["none / - / -", "-", "-"]
    assert not r.raised and not r.completed


def test_exit_status_a_failsafe_beats_an_incomplete_run() -> None:
    done = rows.RunResult(0, 2, result="completed")
    late = rows.RunResult(1, 2, result="timeout (900 s, running)")
    fired = rows.RunResult(
        2, 2, result="completed", failsafes=[JournalFailsafe("leak", "", "", "")]
    )
    assert rows.exit_status([done, done]) == 0
    assert rows.exit_status([done, late]) == 3
    assert rows.exit_status([late, fired]) == 1


def test_host_busy_share_from_proc_stat(tmp_path: Path) -> None:
    stat = tmp_path / "stat"
    stat.write_text("cpu  100 0 50 800 50 0 0 0 0 0\ncpu0 1 2 3\n", encoding="ascii")
    before = watch.host_cpu_ticks(stat)
    assert before == (150, 1000)
    stat.write_text("cpu  250 10 90 850 50 0 0 0 0 0\n", encoding="ascii")
    after = watch.host_cpu_ticks(stat)
    assert watch.host_busy_share(before, after) == pytest.approx(200 / 250)
    assert watch.host_busy_share(after, after) is None
    assert watch.host_cpu_ticks(tmp_path / "none") is None


@pytest.mark.parametrize(
    ("line", "state"),
    [
        ("idle, waiting for START: mode MANUAL, disarmed, sensors ok 4/4, active none", "idle"),
        ("running: mode ALT_HOLD, armed, sensors ok 4/4, active wall", "running"),
        ("failsafe: mode ALT_HOLD, disarmed, sensors ok 4/4, active none", "failsafe"),
        ("starting, waiting for autopilot", "starting"),
        ("", ""),
    ],
)
def test_the_lifecycle_state_is_read_off_the_status_line(line: str, state: str) -> None:
    assert watch.lifecycle_state(line) == state


def test_the_outcome_names_the_latching_failsafe_or_the_end_reason() -> None:
    fine = {"mission": {"aborted": False}}
    assert rows.outcome("finished", fine) == "completed"
    last = {"fault": "thruster_fault", "source": "horizontal", "detail": "yaw authority 0.87"}
    answer = {"mission": {"aborted": True}, "last_failsafe": last}
    assert rows.outcome("failsafe", answer) == (
        "failsafe thruster_fault:horizontal (yaw authority 0.87)"
    )
    timeout = {"mission": {"aborted": True, "reason": "timeout: wall"}}
    assert rows.outcome("finished", timeout) == "finished: timeout: wall"


def test_the_notify_listener_reads_status_lines_and_watchdog_pings(tmp_path: Path) -> None:
    path = tmp_path / "notify.sock"
    path.write_bytes(b"")  # a regular file is not replaced ...
    with pytest.raises(OSError, match="in use"):
        watch.NotifyListener(path)
    path.unlink()
    watch.NotifyListener(path).close()  # ... a socket left by an earlier run is
    listener = watch.NotifyListener(path)
    with socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM) as app:
        app.sendto(b"READY=1\nSTATUS=idle, waiting for START: mode MANUAL", str(path))
        app.sendto(b"WATCHDOG=1", str(path))
        assert listener.receive(5.0)
        assert watch.lifecycle_state(listener.status) == "idle"
        assert listener.receive(5.0)
    assert len(listener.pings) == 1
    t = listener.pings[0]
    assert listener.longest_ping_gap(t - 1.0, t + 3.0) == pytest.approx(3.0)
    listener.close()


# -- the journal and the recording ------------------------------------------------------------
def test_the_journal_gives_every_activation_and_skips_non_json() -> None:
    lines = [
        "Traceback (most recent call last):",
        json.dumps({"event": "failsafe", "fault": "sensor_stale", "source": "ping1d",
                    "reaction": "pause_hold", "active": True, "detail": "no reading for 2.1 s"}),
        json.dumps({"event": "failsafe", "fault": "sensor_stale", "source": "ping1d",
                    "reaction": "pause_hold", "active": False, "detail": ""}),
        "{not json",
        json.dumps({"event": "running"}),
    ]  # fmt: skip
    events = journal_events(lines)
    assert [e["event"] for e in events] == ["failsafe", "failsafe", "running"]
    (only,) = journal_failsafes(events)
    assert only == JournalFailsafe("sensor_stale", "ping1d", "pause_hold", "no reading for 2.1 s")
    assert str(only) == "sensor_stale:ping1d (no reading for 2.1 s)"


def _telemetry(
    t0: float, t1: float, servo_fields: dict[str, float], att: dict[str, float]
) -> list[RecordedMessage]:
    """ATTITUDE at 10 Hz (time_boot_ms), SERVO_OUTPUT_RAW at 5 Hz (time_usec), as ArduSub sends."""
    out: list[RecordedMessage] = []
    for i in range(round((t1 - t0) / 0.1) + 1):
        t = t0 + i * 0.1
        fields = att | {"time_boot_ms": float(round(t * 1000))}
        out.append(RecordedMessage(t, Topics.TELEMETRY, MavlinkTelemetry(t, "ATTITUDE", fields)))
        if i % 2 == 0:
            usec = {"time_usec": float(round(t * 1e6))}
            msg = MavlinkTelemetry(t, "SERVO_OUTPUT_RAW", servo_fields | usec)
            out.append(RecordedMessage(t, Topics.TELEMETRY, msg))
    return out


def _running(since: float) -> RecordedMessage:
    life = LifecycleStatus(since, "running", since, True, "START", "operator", "start accepted")
    return RecordedMessage(since, Topics.LIFECYCLE, life)


def test_the_replayed_margins_are_those_of_the_watch_fed_from_the_start_on() -> None:
    nominal = C.yaw_rate_gain_deg_s * math.sqrt(0.15 - C.yaw_dead_band)
    # before START: slow turns (0.5 of nominal) that the run's fresh watch must not see
    before = _telemetry(0.0, 20.0, servo(yaw=0.15), attitude(0.0, 0.5 * nominal))
    # the run: healthy turns, then 0.87 of nominal (a lost horizontal)
    healthy = _telemetry(30.0, 40.0, servo(yaw=0.15), attitude(0.0, nominal))
    slow = _telemetry(40.1, 50.0, servo(yaw=0.15), attitude(0.0, 0.87 * nominal))
    messages = [*before, _running(30.0), *healthy, *slow]
    assert run_started_at(messages) == 30.0

    direct = ThrusterWatch(C)
    for m in [*healthy, *slow]:
        f = m.message.fields
        if m.message.name == "ATTITUDE":
            direct.offer_attitude(f, m.message.stamp)
        else:
            direct.offer_servo(f, m.message.stamp)
    replayed = replay_thrusters(messages, C, 30.0)
    assert replayed == ThrusterMargins(direct.check(), direct.fault())
    assert replayed.detected is not None and replayed.detected[0] == "horizontal"
    assert replayed.check.lowest_yaw_authority == pytest.approx(0.87, abs=0.01)
    # from before the START the margins would be the slow turns'
    early = replay_thrusters(messages, C, 0.0).check.lowest_yaw_authority
    assert early == pytest.approx(0.5, abs=0.01)


def test_arrival_jitter_is_the_delay_beyond_the_smallest() -> None:
    messages = _telemetry(0.0, 9.9, servo(), attitude())  # 100 ATTITUDE, on time
    late = []
    for m in messages:
        msg = m.message
        if msg.name == "ATTITUDE" and round(msg.stamp * 10) == 50:  # one 250 ms late
            msg = MavlinkTelemetry(msg.stamp + 0.25, msg.name, msg.fields)
        late.append(RecordedMessage(msg.stamp, m.topic, msg))
    j = arrival_jitter(late, 0.0)
    assert j is not None and j.samples == 100
    assert j.p50_ms == pytest.approx(0.0, abs=1e-6)
    assert j.p99_ms == pytest.approx(0.0, abs=1e-6)  # 1 in 100 is beyond the 99th percentile
    assert j.max_ms == pytest.approx(250.0)
    assert j.longest_gap_s == pytest.approx(0.35)
    assert j.longest_period_ms == pytest.approx(100.0)  # the autopilot sent it on time
    assert arrival_jitter(late, 20.0) is None


def _truth(stamp: float, distance_m: float, label: int = 0) -> RecordedMessage:
    t = SimTruth(stamp, stamp, label, 1, distance_m, (0.0, 0.0, 0.0))
    return RecordedMessage(stamp, Topics.GROUND_TRUTH, t)


def _ping(stamp: float, distance_m: float) -> RecordedMessage:
    reading = RangeReading(stamp, distance_m, 0.9)
    return RecordedMessage(stamp, Topics.PING1D, reading)


def _wall_fault(stamp: float, detail: str) -> RecordedMessage:
    event = FailsafeEvent(stamp, "wall_too_close", "wall", "pause_hold", True, detail, 1)
    return RecordedMessage(stamp, Topics.FAILSAFE, event)


def test_wall_truth_sets_each_wall_too_close_against_the_truth_before_it() -> None:
    # following at ~0.8 m from the sonar head; a corner (label 1) brings the next wall to
    # 0.3 m; then a true approach to 0.40 m (fault at 52 s), later a false reading (fault at
    # 80 s) while the truth stays at 0.8 m
    truths = [_truth(10.0 + 0.1 * i, 0.8) for i in range(300)]  # 10..39.9 s
    truths += [_truth(40.0 + 0.1 * i, 0.3, label=1) for i in range(30)]  # the corner
    truths += [_truth(43.0 + 0.1 * i, 0.8 - 0.04 * min(i, 10)) for i in range(100)]  # to 0.40
    truths += [_truth(53.0 + 0.1 * i, 0.8) for i in range(300)]
    pings = [_ping(50.6, 0.43), _ping(79.0, 0.31), _ping(70.0, 0.2)]
    before = [_truth(1.0, 0.1), _wall_fault(2.0, "0.10 m (ping1d)")]  # before START: not seen
    messages = sorted(
        [
            *before,
            _running(10.0),
            *truths,
            *pings,
            _wall_fault(52.0, "0.41 m (sonar 180°)"),
            _wall_fault(80.0, "0.31 m (ping1d)"),
        ],
        key=lambda m: m.time,
    )
    w = wall_truth(messages, 10.0, 1.5)
    assert w is not None and w.samples == 730
    assert w.episodes == (
        WallEpisode(52.0, "0.41 m (sonar 180°)", 1.5, pytest.approx(0.40), 0.43),
        WallEpisode(80.0, "0.31 m (ping1d)", 1.5, pytest.approx(0.8), 0.31),
    )
    assert _cells(rows.format_row(rows.RunResult(0, 0, walls=w)))[-1] == "0.40, 0.80"
    assert _cells(rows.format_row(rows.RunResult(0, 0, walls=WallTruth(9, ()))))[-1] == "none"
    notes = rows.wall_notes(rows.RunResult(0, 0, walls=w))
    assert notes[1] == (
        "wall_too_close on 0.31 m (ping1d): in the 1.5 s before it the closest true distance"
        " was 0.80 m, the closest Ping1D reading 0.31 m"
    )
    # no truth recorded (a real autopilot): nothing to say
    assert (
        wall_truth([m for m in messages if m.topic is not Topics.GROUND_TRUTH], 10.0, 1.5) is None
    )
    assert rows.wall_notes(rows.RunResult(0, 0)) == []


def test_stall_argument() -> None:
    assert lfa.parse_args(["--seeds", "0"]).stall_sim is None
    assert lfa.parse_args(["--seeds", "0", "--stall-sim", "0.5/10"]).stall_sim == (0.5, 10.0)
    for bad in ("0.5", "10/0.5", "0/3", "a/b"):
        with pytest.raises(SystemExit):
            lfa.parse_args(["--seeds", "0", "--stall-sim", bad])


def test_the_pauser_stops_and_continues_the_child_on_its_schedule() -> None:
    sent: list[tuple[int, int]] = []
    pauser = Pauser(42, 0.5, 10.0, send=lambda pid, sig: sent.append((pid, sig)))
    assert pauser.due() == math.inf
    pauser.begin(100.0)
    for now in (100.0, 109.9):  # nothing due yet
        pauser.step(now)
    assert sent == [] and pauser.due() == 110.0
    pauser.step(110.2)  # a late wake-up stops it now, for the whole stop_s
    assert sent == [(42, signal.SIGSTOP)] and pauser.due() == pytest.approx(110.7)
    pauser.step(110.7)
    assert sent[-1] == (42, signal.SIGCONT) and pauser.due() == pytest.approx(120.2)
    pauser.step(120.2)
    assert sent[-1] == (42, signal.SIGSTOP) and pauser.stops == 2
    pauser.resume()  # the mission ended while stopped: continued, nothing more
    assert sent[-1] == (42, signal.SIGCONT) and not pauser.stopped
    assert pauser.due() == math.inf
    pauser.resume()
    assert len(sent) == 4
    with pytest.raises(ValueError, match="stop < period"):
        Pauser(42, 1.0, 1.0)


# -- cleanup ----------------------------------------------------------------------------------
def test_children_stop_last_started_first_and_sigkill_one_that_ignores_sigterm() -> None:
    fakes = FakeProcesses([{}, {"honours": ()}, {"exited": 1}])
    children = Children(7.0, spawn=fakes.spawn, signal_group=fakes.signal_group)
    with children:
        for name in ("load0", "sim", "app"):
            children.start(name, [name])
    load, sim, app = fakes.spawned
    assert [(s.name, s.how, s.returncode) for s in children.stopped] == [
        ("app", "exited", 1),  # already gone: not signalled
        ("sim", "killed", -signal.SIGKILL),
        ("load0", "terminated", -signal.SIGTERM),
    ]
    assert fakes.group_signals == [
        (sim.pid, signal.SIGTERM),
        (sim.pid, signal.SIGCONT),  # a stopped child must run to see the SIGTERM
        (sim.pid, signal.SIGKILL),
        (load.pid, signal.SIGTERM),
        (load.pid, signal.SIGCONT),  # it may be gone already: no harm
    ]
    assert sim.waits == [7.0, None]
    assert app.signals == []
    assert all(p.spawn_kwargs["stdin"] == subprocess.DEVNULL for p in fakes.spawned)
    assert children.children == []


def _interrupted_run(children: Children) -> None:
    with children:
        children.start("load0", ["x"])
        children.start("app", ["y"])
        raise KeyboardInterrupt  # Ctrl-C while the mission runs


def test_ctrl_c_during_a_run_stops_every_child() -> None:
    fakes = FakeProcesses()
    children = Children(spawn=fakes.spawn, signal_group=fakes.signal_group)
    with pytest.raises(KeyboardInterrupt):
        _interrupted_run(children)
    assert [p.poll() for p in fakes.spawned] == [-signal.SIGTERM, -signal.SIGTERM]
    assert [s.name for s in children.stopped] == ["app", "load0"]


def test_a_second_ctrl_c_while_stopping_still_stops_the_rest() -> None:
    fakes = FakeProcesses()
    calls = []

    def interrupted_once(pid: int, sig: int) -> None:
        calls.append(pid)
        if len(calls) == 1:
            raise KeyboardInterrupt
        fakes.signal_group(pid, sig)

    children = Children(spawn=fakes.spawn, signal_group=interrupted_once)
    children.start("load0", ["x"])
    children.start("app", ["y"])
    with pytest.raises(KeyboardInterrupt):
        children.stop_all()
    assert [p.poll() for p in fakes.spawned] == [-signal.SIGTERM, -signal.SIGTERM]


def test_a_real_child_runs_in_its_own_group_and_is_gone_afterwards() -> None:
    children = Children(30.0)
    with children:
        proc = children.start("reader", [sys.executable, "-c", "import signal; signal.pause()"])
        assert os.getpgid(proc.pid) == proc.pid  # its own session: Ctrl-C reaches only us
    (stopped,) = children.stopped
    assert (stopped.how, stopped.returncode) == ("terminated", -signal.SIGTERM)
    with pytest.raises(ProcessLookupError):
        os.kill(proc.pid, 0)


def test_a_recorded_run_records_the_truth_and_the_wall_checks_inputs(tmp_path: Path) -> None:
    """The bench config switches the simulator's truth off; a recorded run turns it back on."""
    repo = Path(__file__).resolve().parents[2]

    def options(record: bool) -> lfa.Options:
        return lfa.Options(repo / "config.toml", 0, 1, 600.0, 60.0, record)

    more = lfa._overrides(3, options(True), tmp_path)
    assert more["sim.endpoints.autopilot.ground_truth"] is True
    assert {"sim.truth", "sensors.ping1d", "sensors.sonar"} <= set(more["ops.recording.topics"])
    config = bench_config(repo / "config.toml", tmp_path, more)
    assert load_config(config).root.sim.endpoints.autopilot.ground_truth
    bare = lfa._overrides(3, options(False), tmp_path)
    assert "sim.endpoints.autopilot.ground_truth" not in bare
    assert "ops.recording.enabled" not in bare
