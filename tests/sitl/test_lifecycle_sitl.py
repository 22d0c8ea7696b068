"""The mission lifecycle and the pilot takeover against the real ArduSub firmware (SITL).

Three processes per test, as on the vehicle: the firmware (the ``sitl`` fixture), ``rovapp sim``
(only for its Ping1D and Ping360 UDP devices: its own MAVLink endpoint stays unused on free
ports) and ``rovapp run`` as the installed service runs it: ``[app] start = "operator"``, the
status socket in the test's directory, JSON logs to a file, READY on a fake NOTIFY_SOCKET, and
``[vehicle] connection`` on the firmware's SERIAL0. The compass and the depth are the firmware's
own ATTITUDE and SCALED_PRESSURE2, so START's sensor checks run on real telemetry. Two settings
differ from the shipped config, both about the tank rovapp sim models and the firmware's vehicle
is not in (see :class:`Service`): no dead-thruster detector, and a 10 m depth limit.

The operator is the CLI (``rovapp mission COMMAND --json``), the topside pilot a GCS on SERIAL2
(:class:`~rovapp.testing_sitl.GcsPilot`: sysid 255, MANUAL_CONTROL at 25 Hz) and what the
firmware does is read on SERIAL1 (:class:`~rovapp.testing_sitl.Observer`: RC_CHANNELS at 50 Hz,
HEARTBEATs). Every wait is bounded; the observation windows (the vehicle stays idle, the pilot
keeps the vehicle) are polls of rovapp's status until a deadline.

The takeover time (target ≤ 0.3 s, docs/operator.md) is measured from the pilot's first
off-centre MANUAL_CONTROL (``GcsPilot.first_input_at``) to rovapp's last driving frame, whose wall
time is the ``pilot takeover: rovapp yields`` log line's timestamp minus its
``last_drive_age_s``. Each firmware run measures ``ROVAPP_SITL_TAKEOVER_RUNS`` (default 3)
takeovers, with STOP and START between them, with the firmware's simulated RC receiver and
without one (``SIM_RC_FAIL=1`` from boot, as on a BlueROV2). Run with ``-s`` to see the numbers.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import signal
import socket
import statistics
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path
from typing import IO, Any

import pytest

from rovapp.bench.stack import bench_config
from rovapp.commands.status import query_status
from rovapp.testing_sitl import (
    ARDUSUB_MODES,
    CHANNEL_FORWARD,
    NEUTRAL_PWM,
    GcsPilot,
    HeartbeatSample,
    Observer,
    Sample,
    SitlProcess,
    manual_control_pwm,
)
from tests.helpers import SIM_MAIN

pytestmark = [pytest.mark.slow, pytest.mark.timeout(120)]

ROOT = Path(__file__).resolve().parents[2]
ALT_HOLD = ARDUSUB_MODES["ALT_HOLD"]
MANUAL = ARDUSUB_MODES["MANUAL"]
PILOT_X = 800
PILOT_PWM = manual_control_pwm(PILOT_X)  # 1660 at ArduSub's default joystick gain 0.5
NEUTRAL4 = (NEUTRAL_PWM,) * 4
TAKEOVER_BOUND_S = 0.3
#: How long the pilot pushes at most, waiting for rovapp to yield.
YIELD_WAIT_S = 5.0
#: Takeovers per firmware run (STOP / START between them); more with the environment variable.
TAKEOVER_RUNS = int(os.environ.get("ROVAPP_SITL_TAKEOVER_RUNS", "3"))
YIELD_EVENT = "pilot takeover: rovapp yields"
#: After the yield rovapp's neutral and release frames show until the pilot's next frame
#: (25 Hz): RC_CHANNELS is the pilot's alone from this long after the yield's log line.
SETTLE_S = 0.15


def ch3to6(sample: Sample) -> tuple[int, ...]:
    """RC_CHANNELS 3..6 (throttle, yaw, forward, lateral: the channels rovapp drives)."""
    return sample.values[2:6]


def wall_time(iso: str) -> float:
    """``time.time()`` of a structlog ISO UTC timestamp (``2026-01-01T00:00:00.123456Z``)."""
    return datetime.fromisoformat(iso).timestamp()


# --------------------------------------------------------------------------------------------
# rovapp sim + rovapp run against the firmware


class Service:
    """``rovapp sim`` (sensors only) and ``rovapp run`` on the firmware's SERIAL0.

    ``overrides``: further dotted config keys over the shipped ``config.toml``.

    Logs go to files in ``directory`` (never a pipe that can fill); :meth:`stop` ends both
    processes (SIGTERM, bounded wait, SIGKILL).
    """

    def __init__(
        self, sitl: SitlProcess, directory: Path, overrides: dict[str, Any] | None = None
    ) -> None:
        self.directory = directory
        self.socket = directory / "status.sock"
        self.log_path = directory / "rovapp.log"
        self.sim_log_path = directory / "sim.log"
        self.config = bench_config(
            ROOT / "config.toml",
            directory,
            {
                "app.start": "operator",
                "vehicle.connection": f"tcp:127.0.0.1:{sitl.ports.serial0}",
                # The dead-thruster detector's healthy turn model is fitted to rovapp sim; the
                # firmware's own vehicle turns at ~0.45 of it, so within 8-30 s of driving it
                # trips a false thruster_fault:horizontal (disarm). Not what these tests test.
                "safety.thrusters.enabled": False,
                # 3.0 m is the tank's depth limit; the firmware's vehicle is in open water.
                "safety.max_depth_m": 10.0,
                **(overrides or {}),
            },
        )
        self.sim: subprocess.Popen[bytes] | None = None
        self.app: subprocess.Popen[bytes] | None = None
        self._files: list[IO[bytes]] = []
        self._notify: socket.socket | None = None
        #: Wall-clock time READY=1 arrived.
        self.ready_at = math.nan
        #: The STATUS= line sent with READY=1.
        self.ready_status = ""

    # -- processes

    def start(self, timeout: float = 30.0) -> None:
        """Start the simulator, then the service; return once the service sent READY=1."""
        notify = self._notify = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
        notify.bind(str(self.directory / "notify.sock"))
        notify.settimeout(0.5)
        sim_log = self.sim_log_path.open("wb")
        self._files.append(sim_log)
        self.sim = subprocess.Popen(
            [sys.executable, "-c", SIM_MAIN, str(self.config)],
            stdin=subprocess.DEVNULL,
            stdout=sim_log,
            stderr=subprocess.STDOUT,
        )
        deadline = time.monotonic() + timeout
        self._poll(
            lambda: "listening" in self.sim_log_path.read_text(errors="replace"),
            deadline,
            "rovapp sim listening",
        )
        app_log = self.log_path.open("wb")
        self._files.append(app_log)
        env = {
            **os.environ,
            "NOTIFY_SOCKET": str(self.directory / "notify.sock"),
            "RUNTIME_DIRECTORY": str(self.directory / "run"),
        }
        self.app = subprocess.Popen(
            [sys.executable, "-m", "rovapp", "run", "--config", str(self.config)],
            stdin=subprocess.DEVNULL,
            stdout=app_log,
            stderr=subprocess.STDOUT,
            env=env,
        )
        while True:
            try:
                data = notify.recv(65536).decode()
            except TimeoutError:
                data = ""
            fields = dict(line.split("=", 1) for line in data.splitlines() if "=" in line)
            if fields.get("READY") == "1":
                self.ready_at = time.time()
                self.ready_status = fields.get("STATUS", "")
                return
            self._check_alive()
            if time.monotonic() > deadline:
                raise AssertionError(f"rovapp run: no READY=1 within {timeout} s\n{self.tail()}")

    def _poll(self, condition: Callable[[], bool], deadline: float, what: str) -> None:
        while not condition():
            self._check_alive()
            if time.monotonic() > deadline:
                raise AssertionError(f"{what}: timed out\n{self.tail()}")
            time.sleep(0.05)

    def _check_alive(self) -> None:
        for name, proc in (("rovapp sim", self.sim), ("rovapp run", self.app)):
            if proc is not None and proc.poll() is not None:
                raise AssertionError(f"{name} exited with {proc.returncode}\n{self.tail()}")

    def stop(self) -> None:
        """SIGTERM the service, then the simulator; SIGKILL what does not end in time."""
        for proc in (self.app, self.sim):
            if proc is None:
                continue
            if proc.poll() is None:
                proc.send_signal(signal.SIGTERM)
            try:
                proc.wait(timeout=15)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(timeout=15)
        for handle in self._files:
            handle.close()
        if self._notify is not None:
            self._notify.close()

    # -- the operator's view

    def status(self) -> dict[str, Any]:
        """The status socket's answer (what ``rovapp status --json`` prints)."""
        return query_status(self.socket, timeout=3.0)

    def lifecycle(self) -> dict[str, Any]:
        """The status answer's ``lifecycle`` part."""
        answer: dict[str, Any] = self.status()["lifecycle"]
        return answer

    def poll_status(
        self, predicate: Callable[[dict[str, Any]], bool], timeout: float
    ) -> dict[str, Any] | None:
        """Poll the status (every 20 ms) until ``predicate`` holds: that answer, or None."""
        deadline = time.monotonic() + timeout
        while True:
            answer = self.status()
            if predicate(answer):
                return answer
            self._check_alive()
            if time.monotonic() > deadline:
                return None
            time.sleep(0.02)

    def wait_status(
        self, predicate: Callable[[dict[str, Any]], bool], timeout: float, what: str
    ) -> dict[str, Any]:
        """:meth:`poll_status`, failing the test when ``predicate`` does not come true."""
        answer = self.poll_status(predicate, timeout)
        if answer is None:
            raise AssertionError(f"{what}: not within {timeout} s; last {self.lifecycle()}")
        return answer

    def mission(self, command: str) -> dict[str, Any]:
        """``rovapp mission COMMAND --json``: the answer, with ``exit`` = the exit code."""
        done = subprocess.run(
            [*_ROVAPP, "mission", command, "--json", "--socket", str(self.socket)],
            capture_output=True,
            text=True,
            timeout=30,
            check=False,
        )
        answer: dict[str, Any] = json.loads(done.stdout)
        answer["exit"] = done.returncode
        return answer

    def command(self, command: str, state: str) -> float:
        """A mission command that must be accepted and end in ``state``; when rovapp answered.

        The time is the wall-clock timestamp of rovapp's ``operator command`` log line (written
        once the command was carried out), not when the CLI process returned.
        """
        since = time.time()
        answer = self.mission(command)
        assert answer["exit"] == 0 and answer["accepted"], answer
        assert answer["state"] == state, answer
        lines = [e for e in self.events("operator command", since) if e["command"] == command]
        assert len(lines) == 1, lines
        return float(lines[0]["t"])

    # -- the service's log

    def events(self, event: str, since: float = -math.inf) -> list[dict[str, Any]]:
        """rovapp's JSON log lines of ``event`` stamped at or after ``since`` (wall clock).

        Each gets ``t``, its timestamp as ``time.time()``.
        """
        found = []
        for line in self.log_path.read_text(errors="replace").splitlines():
            try:
                entry = json.loads(line)
            except ValueError:
                continue  # a line being written, or not JSON
            if not isinstance(entry, dict) or entry.get("event") != event:
                continue
            entry["t"] = wall_time(entry["timestamp"])
            if entry["t"] >= since:
                found.append(entry)
        return found

    def problems(self) -> list[str]:
        """Every warning and error rovapp logged, one ``event (component)`` each."""
        out = []
        for line in self.log_path.read_text(errors="replace").splitlines():
            with contextlib.suppress(ValueError):
                entry = json.loads(line)
                if isinstance(entry, dict) and entry.get("level") in {"warning", "error"}:
                    out.append(f"{entry.get('event')} ({entry.get('component')})")
        return out

    def tail(self, lines: int = 30) -> str:
        """The end of rovapp's log."""
        try:
            text = self.log_path.read_text(errors="replace")
        except OSError:
            return ""
        return "rovapp log:\n" + "\n".join(text.splitlines()[-lines:])


_ROVAPP = (sys.executable, "-m", "rovapp")


@pytest.fixture
def service(sitl: SitlProcess, tmp_path: Path) -> Iterator[Service]:
    """rovapp sim + rovapp run on the firmware, READY; both ended after the test."""
    svc = Service(sitl, tmp_path)
    try:
        svc.start()
        yield svc
    finally:
        svc.stop()
        problems = svc.problems() if svc.log_path.exists() else []
        counts = {p: problems.count(p) for p in dict.fromkeys(problems)}
        print("\nrovapp warnings/errors:", ", ".join(f"{p} x{n}" for p, n in counts.items()))


# --------------------------------------------------------------------------------------------
# Steps


def armed_in(mode: int) -> Callable[[HeartbeatSample], bool]:
    """A HEARTBEAT predicate: armed, in ``mode``."""
    return lambda hb: hb.armed and hb.custom_mode == mode


def start_mission(service: Service, observer: Observer) -> float:
    """START (the CLI): accepted, and the firmware armed in ALT_HOLD; rovapp's answer time."""
    since = time.time()
    answered = service.command("start", "running")
    observer.wait_heartbeat(
        armed_in(ALT_HOLD), since=since, timeout=3.0, what="armed ALT_HOLD HEARTBEAT"
    )
    return answered


def keep_running(service: Service, seconds: float) -> int:
    """Poll for ``seconds``: rovapp stays ``running`` and armed, and drives; frames sent."""
    before = service.lifecycle()["frames_sent"]
    deadline = time.monotonic() + seconds
    answer = service.status()
    while time.monotonic() < deadline:
        answer = service.status()
        assert answer["lifecycle"]["state"] == "running", answer["lifecycle"]
        assert answer["armed"] is True and answer["mode"] == "ALT_HOLD", answer
        time.sleep(0.1)
    frames: int = answer["lifecycle"]["frames_sent"]
    assert frames >= before + 15 * seconds, (before, frames)  # >= 20 Hz while driving
    return frames


def stop_mission(service: Service, observer: Observer) -> None:
    """STOP (the CLI): idle, and the firmware disarmed."""
    since = time.time()
    service.command("stop", "idle")
    observer.wait_heartbeat(lambda hb: not hb.armed, since=since, timeout=3.0, what="disarmed")


def hold_still(service: Service, seconds: float, state: str) -> int:
    """Poll for ``seconds``: rovapp stays in ``state`` and sends nothing; its frames_sent."""
    frames: int = service.lifecycle()["frames_sent"]
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        now = service.lifecycle()
        assert now["state"] == state, now
        assert now["frames_sent"] == frames, (frames, now)
        time.sleep(0.1)
    return frames


@dataclass(frozen=True)
class Takeover:
    """One measured joystick takeover (wall-clock times, ``time.time()``)."""

    first_input: float  # the pilot's first off-centre MANUAL_CONTROL left
    yielded: float | None  # rovapp's yield log line (None: no yield within YIELD_WAIT_S)
    last_drive: float | None  # rovapp's last driving frame left
    detail: str  # the takeover's sign
    samples: int  # RC_CHANNELS samples rovapp's takeover watch judged meanwhile ...
    pilot_samples: int  # ... and how many of them it took for the pilot's
    #: The observer's RC_CHANNELS samples while rovapp still drove, and how many of them
    #: carried the pilot's value: what the firmware applied, whatever rovapp saw.
    observed: int
    observed_pilot: int

    @property
    def takeover_s(self) -> float | None:
        """First input → rovapp's last driving frame (the target's measure)."""
        return None if self.last_drive is None else self.last_drive - self.first_input

    @property
    def yield_s(self) -> float | None:
        """First input → rovapp's yield (its neutral and release frames had left by then)."""
        return None if self.yielded is None else self.yielded - self.first_input

    def describe(self) -> str:
        """One line for the test's output."""
        if self.takeover_s is None or self.yield_s is None:
            head = f"NO yield within {YIELD_WAIT_S} s"
        else:
            head = (
                f"{self.detail}; first input -> last driving frame {self.takeover_s:.3f} s, "
                f"-> yield {self.yield_s:.3f} s"
            )
        seen = (
            f"; observer: the pilot's value in {self.observed_pilot} of {self.observed} samples "
            "while rovapp drove"
            if self.observed
            else ""
        )
        return (
            f"{head}; rovapp judged {self.samples} RC_CHANNELS samples, "
            f"{self.pilot_samples} the pilot's{seen}"
        )


def joystick_takeover(service: Service, observer: Observer, pilot: GcsPilot) -> Takeover:
    """The pilot pushes forward (x = 800, 25 Hz); rovapp yields and the pilot has the vehicle.

    Returns the measurement, also when rovapp did not yield within ``YIELD_WAIT_S`` (the pilot
    still pushing then: the caller stops the pilot and the mission).
    """
    before = service.lifecycle()["takeover"]
    since = time.time()
    pilot.reset_first_input()
    pilot.manual_control(x=PILOT_X)
    answer = service.poll_status(lambda a: a["lifecycle"]["state"] != "running", YIELD_WAIT_S)
    first = pilot.first_input_at
    assert first is not None
    lifecycle = (answer or service.status())["lifecycle"]
    samples, pilot_samples = (
        lifecycle["takeover"][k] - before[k] for k in ("samples", "pilot_samples")
    )

    def observed(until: float) -> tuple[int, int]:
        window = observer.rc_channels(since=first + 0.02, until=until)
        return len(window), sum(s.channel(CHANNEL_FORWARD) == PILOT_PWM for s in window)

    if answer is None:
        return Takeover(first, None, None, "", samples, pilot_samples, *observed(time.time()))
    assert lifecycle["state"] == "pilot", lifecycle
    assert lifecycle["pilot"].startswith(f"rc_channels ch5={PILOT_PWM}"), lifecycle
    assert answer["armed"] is True and answer["mode"] == "ALT_HOLD", answer  # rovapp left both
    (line,) = service.events(YIELD_EVENT, since)
    yielded = float(line["t"])
    last_drive = yielded - float(line["last_drive_age_s"])
    took = Takeover(
        first,
        yielded,
        last_drive,
        lifecycle["pilot"],
        samples,
        pilot_samples,
        *observed(last_drive),
    )

    # The vehicle moves only with the pilot's input, armed in the mode rovapp left; rovapp silent.
    frames = lifecycle["frames_sent"]
    observer.wait_samples(40, since=yielded + SETTLE_S, timeout=3.0)
    window = observer.rc_channels(since=yielded + SETTLE_S)
    assert all(s.channel(CHANNEL_FORWARD) == PILOT_PWM for s in window), [
        ch3to6(s) for s in window if s.channel(CHANNEL_FORWARD) != PILOT_PWM
    ]
    assert all(armed_in(ALT_HOLD)(hb) for hb in observer.heartbeats(since=yielded))
    after = service.lifecycle()
    assert after["state"] == "pilot" and after["frames_sent"] == frames, (frames, after)
    return took


def summary(label: str, runs: list[Takeover]) -> str:
    """min / median / max of both times over the runs that yielded."""

    def stats(values: list[float | None]) -> str:
        got = [v for v in values if v is not None]
        if not got:
            return "-"
        return f"min {min(got):.3f} median {statistics.median(got):.3f} max {max(got):.3f} s"

    missed = sum(r.yielded is None for r in runs)
    return (
        f"{label}: {len(runs)} takeovers ({missed} without a yield within {YIELD_WAIT_S} s); "
        f"first input -> last driving frame {stats([r.takeover_s for r in runs])}; "
        f"first input -> yield {stats([r.yield_s for r in runs])}"
    )


# --------------------------------------------------------------------------------------------
# The scenarios


def test_idle_after_ready_sends_nothing_and_stays_disarmed(
    sitl: SitlProcess, observer: Observer, pilot: GcsPilot, service: Service
) -> None:
    """The installed start: READY, idle, disarmed, not one RC override frame for 8 s."""
    assert service.ready_status.startswith("idle, waiting for START: mode MANUAL, disarmed")
    hold_still(service, 8.0, "idle")
    answer = service.status()
    assert answer["armed"] is False and answer["mode"] == "MANUAL"
    lifecycle = answer["lifecycle"]
    assert lifecycle["frames_sent"] == 0 and lifecycle["output"] == "off", lifecycle
    # The firmware's view: never armed, the sticks are the RC receiver's (centred) throughout.
    heartbeats = observer.heartbeats(since=service.ready_at)
    assert len(heartbeats) >= 7 and not any(hb.armed for hb in heartbeats)
    samples = observer.rc_channels(since=service.ready_at)
    assert len(samples) >= 300  # 50 Hz
    assert all(ch3to6(s) == NEUTRAL4 for s in samples)
    # START's sensor checks would pass on the firmware's telemetry: every sensor healthy.
    sensors = answer["sensors"]
    assert set(sensors) == {"compass", "depth", "ping1d", "sonar"}
    assert {k: v["state"] for k, v in sensors.items()} == dict.fromkeys(sensors, "ok"), sensors


def test_start_pause_resume_stop(
    sitl: SitlProcess, observer: Observer, pilot: GcsPilot, service: Service
) -> None:
    """START arms in ALT_HOLD; PAUSE is neutral within 0.3 s, still armed; RESUME; STOP."""
    started = start_mission(service, observer)
    print(f"\nSTART answered {started - service.ready_at:.2f} s after READY")
    keep_running(service, 2.0)

    # PAUSE: neutral sticks from the next frame, still armed in ALT_HOLD, still sending.
    paused = service.command("pause", "paused")
    observer.wait_samples(60, since=paused + TAKEOVER_BOUND_S, timeout=3.0)
    samples = observer.rc_channels(since=paused - 1.0)
    driving = [s for s in samples if ch3to6(s) != NEUTRAL4]
    assert driving, "rovapp drove nothing before the PAUSE"
    assert driving[-1].t <= paused + TAKEOVER_BOUND_S, [ch3to6(s) for s in driving[-5:]]
    neutral_from = next(s.t for s in samples if s.t > driving[-1].t)
    print(f"PAUSE answered -> RC_CHANNELS neutral from {neutral_from - paused:+.3f} s")
    assert all(armed_in(ALT_HOLD)(hb) for hb in observer.heartbeats(since=paused))
    answer = service.status()
    assert answer["lifecycle"]["state"] == "paused" and answer["lifecycle"]["output"] == "neutral"
    assert answer["armed"] is True and answer["mode"] == "ALT_HOLD"

    # RESUME: it drives again.
    service.command("resume", "running")
    keep_running(service, 2.0)

    # STOP: disarmed, idle, silent; the channels back to the receiver's centred sticks.
    stop_mission(service, observer)
    stopped = time.time()
    frames = hold_still(service, 2.0, "idle")
    answer = service.status()
    assert answer["armed"] is False and answer["lifecycle"]["output"] == "off"
    assert frames > 0
    assert not any(hb.armed for hb in observer.heartbeats(since=stopped))
    assert all(ch3to6(s) == NEUTRAL4 for s in observer.rc_channels(since=stopped))


@pytest.mark.timeout(60 + 20 * TAKEOVER_RUNS)
@pytest.mark.parametrize(
    "sitl", [{}, {"SIM_RC_FAIL": 1}], ids=["rc-receiver", "no-rc-receiver"], indirect=True
)
def test_joystick_takeover_time(
    sitl: SitlProcess, observer: Observer, pilot: GcsPilot, service: Service
) -> None:
    """The pilot's joystick: rovapp yields within the bound, the pilot alone drives (5 runs).

    Without an RC receiver (``SIM_RC_FAIL=1`` from boot) is the BlueROV2's real situation.
    """
    label = "no RC receiver" if sitl.params.get("SIM_RC_FAIL") else "RC receiver"
    runs: list[Takeover] = []
    for run in range(TAKEOVER_RUNS):
        start_mission(service, observer)
        keep_running(service, 3.0)
        took = joystick_takeover(service, observer, pilot)
        runs.append(took)
        print(f"\n{label} run {run + 1}: {took.describe()}")
        pilot.stop_manual_control()
        stop_mission(service, observer)
    print("\n" + summary(label, runs))
    slow = [
        f"run {n}: {r.describe()}"
        for n, r in enumerate(runs, 1)
        if r.takeover_s is None or r.takeover_s > TAKEOVER_BOUND_S
    ]
    assert not slow, "\n".join(slow)


def test_pilot_mode_change(
    sitl: SitlProcess, observer: Observer, pilot: GcsPilot, service: Service
) -> None:
    """The pilot sets MANUAL: rovapp yields (neutral, release), the vehicle stays armed."""
    start_mission(service, observer)
    keep_running(service, 2.0)
    ack = pilot.set_mode("MANUAL")
    answer = service.wait_status(
        lambda a: a["lifecycle"]["state"] == "pilot", timeout=2.0, what="rovapp yields"
    )
    lifecycle = answer["lifecycle"]
    assert lifecycle["pilot"].startswith("mode MANUAL"), lifecycle
    assert answer["armed"] is True and answer["mode"] == "MANUAL", answer
    (line,) = service.events(YIELD_EVENT, ack.sent_at)
    yielded = float(line["t"])
    print(f"\nmode change ACK -> rovapp yields {yielded - ack.acked_at:.3f} s")
    assert yielded - ack.acked_at <= 0.5
    pilot.manual_control(0, 0, 500, 0)  # the pilot's joystick at rest: input for the firmware
    hold_still(service, 3.0, "pilot")
    # rovapp's neutral frame came before its release: centred at once, not its last values.
    samples = observer.rc_channels(since=yielded + 0.05)
    assert len(samples) >= 100 and all(ch3to6(s) == NEUTRAL4 for s in samples)
    heartbeats = observer.heartbeats(since=ack.acked_at)
    assert len(heartbeats) >= 3 and all(armed_in(MANUAL)(hb) for hb in heartbeats)


def test_pilot_disarm(
    sitl: SitlProcess, observer: Observer, pilot: GcsPilot, service: Service
) -> None:
    """The pilot disarms: rovapp goes idle within 2 s and never re-arms."""
    start_mission(service, observer)
    keep_running(service, 2.0)
    ack = pilot.disarm()
    answer = service.wait_status(
        lambda a: a["lifecycle"]["state"] == "idle", timeout=3.0, what="rovapp idle"
    )
    lifecycle = answer["lifecycle"]
    assert "pilot" in lifecycle["reason"] and lifecycle["output"] == "off", lifecycle
    assert answer["armed"] is False
    (line,) = service.events("disarmed by someone else: rovapp stays idle", ack.sent_at)
    seen = observer.wait_heartbeat(lambda hb: not hb.armed, since=ack.sent_at, timeout=1.0)
    print(
        f"\npilot disarm ACK -> disarmed HEARTBEAT {seen.t - ack.acked_at:.3f} s, "
        f"-> rovapp idle {line['t'] - ack.acked_at:.3f} s"
    )
    assert line["t"] - ack.acked_at <= 2.0
    hold_still(service, 6.0, "idle")
    heartbeats = observer.heartbeats(since=seen.t)
    assert len(heartbeats) >= 6 and not any(hb.armed for hb in heartbeats)


def test_resume_after_takeover(
    sitl: SitlProcess, observer: Observer, pilot: GcsPilot, service: Service
) -> None:
    """After a joystick takeover and the pilot letting go, RESUME takes the vehicle back."""
    start_mission(service, observer)
    keep_running(service, 3.0)
    took = joystick_takeover(service, observer, pilot)
    pilot.stop_manual_control()
    assert took.yielded is not None, took.describe()
    let_go = pilot.last_input_at
    assert let_go is not None
    before = service.lifecycle()["takeover"]
    resumed = service.command("resume", "running")
    observer.wait_heartbeat(armed_in(ALT_HOLD), since=resumed, timeout=3.0)
    keep_running(service, 3.0)
    # rovapp's frames, not the pilot's last value (which the firmware would hold for
    # RC_OVERRIDE_TIME = 3 s); no second takeover from that stale value either.
    later = observer.rc_channels(since=resumed + 0.1)
    stale = [s for s in later if s.channel(CHANNEL_FORWARD) == PILOT_PWM]
    after = service.lifecycle()["takeover"]
    watched = {k: after[k] - before[k] for k in before}
    print(
        f"\nRESUME {resumed - let_go:.2f} s after the pilot's last frame; "
        f"{len(stale)} RC_CHANNELS samples still show the pilot's value; "
        f"takeover watch since: {watched}"
    )
    assert not stale
    stop_mission(service, observer)
