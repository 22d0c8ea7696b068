"""The false-alarm sweep on the wall clock, under CPU load: the service against ``rovapp sim``.

``python -m rovapp.demo.fault_scenarios --false-alarms`` runs lockstep missions on a virtual
clock, where a busy host changes nothing. This sweep runs what the vehicle runs: per seed,
``rovapp sim`` (real time; seeded start pose and noise, as ``rovapp demo --seed``) and
``rovapp run`` (the service, ``[app] start = "operator"``) on free loopback ports, optionally
next to ``--load`` busy-loop processes at the harness's own nice level (0 when started plainly:
the service's unit sets no ``Nice=``). It STARTs the mission over the status socket, as
``rovapp mission start`` does, waits for the mission to end (finished, a latching failsafe, an
abort) or the time limit, stops everything (the app first, also on Ctrl-C or SIGTERM; see
:mod:`rovapp.demo.children`) and prints one markdown row per run.

``--stall-sim S/P`` adds what CPU load alone may not bring about: the simulator not run at
all for S seconds every P seconds (SIGSTOP/SIGCONT, :class:`~rovapp.demo.children.Pauser`),
as a host too busy to schedule it would.

Every failsafe counts, also one that only paused the mission: the journal's ``failsafe``
lines. The dead-thruster detector's margins are replayed from the run's recording
(:mod:`rovapp.demo.run_journal`). That the load was real shows in three columns: the
ATTITUDE arrival delay beyond its smallest (p50/p99/max, ms), the longest gap between two
systemd watchdog pings (the control loop pings on its heartbeats; ``WatchdogSec=5s`` kills
the service at 5 s), and the CPU share each busy loop, the app and the simulator got.

Exit status: 0 when every run completed without a failsafe; 1 when any run raised a
failsafe; 3 when none did but a run did not complete (time limit, a process that exited);
2 on a bad config or arguments.
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import tempfile
import time
import tomllib
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NoReturn

from rovapp import __version__
from rovapp.bench.stack import bench_config, process_cpu_s, rovapp_argv
from rovapp.commands.status import query_status
from rovapp.config import load_config
from rovapp.demo import variants
from rovapp.demo.children import Children, Pauser, Process
from rovapp.demo.fault_scenarios import parse_seeds
from rovapp.demo.load_rows import (
    HEADER,
    RunResult,
    exit_status,
    format_row,
    outcome,
    wall_notes,
)
from rovapp.demo.run_journal import (
    arrival_jitter,
    journal_events,
    journal_failsafes,
    read_segments,
    replay_thrusters,
    run_started_at,
    wall_truth,
)
from rovapp.demo.service_watch import (
    NotifyListener,
    host_busy_share,
    host_cpu_ticks,
    lifecycle_state,
)
from rovapp.errors import ConfigError

__all__ = ["BUSY_LOOP", "RECORDED_TOPICS", "Options", "main", "parse_args", "run_seed"]

#: One CPU-load process: a pure busy loop (it never sleeps, never yields the core by itself).
BUSY_LOOP = "while True:\n    pass\n"
#: What the app records for the analysis (the telemetry is ~40 messages a second; the
#: simulator's ground truth and the Ping1D 10 Hz each, the sonar's scans 5 Hz): the wall
#: check's inputs with them, so that a ``wall_too_close`` can be set against the truth.
RECORDED_TOPICS = [
    "vehicle.telemetry",
    "safety.*",
    "mission.lifecycle",
    "sim.truth",
    "sensors.ping1d",
    "sensors.sonar",
]
#: How far before a ``wall_too_close`` the truth is searched: the hold (1 s) and the
#: supervisor's reaction time.
_WALL_WINDOW_PAD_S = 0.5
#: Lifecycle states in which the run is over (``running`` and ``paused`` go on).
ENDED = frozenset({"finished", "aborted", "failsafe", "pilot", "idle"})
#: systemd's WatchdogSec in the shipped unit.
WATCHDOG_S = 5.0
_START_RETRY_S = 2.0
_SOCKET_PATH_MAX = 100  # sun_path holds 108 bytes on Linux, 104 elsewhere


class _Interrupted(KeyboardInterrupt):
    """SIGTERM (or SIGHUP) to the harness: stop as on Ctrl-C."""


def _on_signal(signum: int, _frame: object) -> NoReturn:
    raise _Interrupted(signal.Signals(signum).name)


def _cpu(procs: Sequence[Process]) -> list[float | None]:
    return [process_cpu_s(p.pid) for p in procs]


def _shares(before: list[float | None], after: list[float | None], dt: float) -> list[float]:
    return [
        (b - a) / dt
        for a, b in zip(before, after, strict=True)
        if a is not None and b is not None and dt > 0
    ]


def _alive(result: RunResult, procs: dict[str, Process]) -> bool:
    for name, proc in procs.items():
        code = proc.poll()
        if code is not None:
            result.result = f"error: {name} exited {code}"
            return False
    return True


def _wait_idle(
    notify: NotifyListener, procs: dict[str, Process], result: RunResult, limit_s: float
) -> bool:
    deadline = time.monotonic() + limit_s
    while time.monotonic() < deadline:
        notify.receive(deadline - time.monotonic())
        if lifecycle_state(notify.status) == "idle":
            return True
        if not _alive(result, procs):
            return False
    result.result = f"error: not idle after {limit_s:g} s ({notify.status or 'no STATUS='})"
    return False


def _start(sock: Path, procs: dict[str, Process], result: RunResult, limit_s: float) -> bool:
    """START over the status socket, retried while refused (sensors not yet healthy)."""
    deadline = time.monotonic() + limit_s
    reasons: list[str] = []
    while time.monotonic() < deadline and _alive(result, procs):
        try:
            answer = query_status(sock, 15.0, {"request": "command", "command": "start"})
        except (OSError, ValueError) as exc:  # the socket not there yet, or a torn answer
            answer = {"error": str(exc)}
        if answer.get("accepted"):
            return True
        reasons = [str(r) for r in answer.get("reasons") or [answer.get("error", "?")]]
        time.sleep(_START_RETRY_S)  # a script's retry, not a test; the app is untouched
    if result.result == "error":
        result.result = "error: START refused: " + "; ".join(reasons)
    return False


def _mission_end(
    notify: NotifyListener,
    procs: dict[str, Process],
    result: RunResult,
    limit_s: float,
    pauser: Pauser | None,
) -> str | None:
    """Wait for an end state; ``None`` on the time limit or a process that exited."""
    deadline = time.monotonic() + limit_s
    under_way = False  # the STATUS= of the START itself may still be on its way
    if pauser is not None:
        pauser.begin(time.monotonic())
    while time.monotonic() < deadline:
        if pauser is not None:
            pauser.step(time.monotonic())
        wake = min(deadline, pauser.due() if pauser is not None else deadline)
        if not notify.receive(min(1.0, wake - time.monotonic())):
            if not _alive(result, procs):
                return None
            continue
        state = lifecycle_state(notify.status)
        under_way = under_way or state in ("running", "paused")
        if under_way and state in ENDED:
            return state
        if not _alive(result, procs):
            return None
    result.result = f"timeout ({limit_s:g} s, {lifecycle_state(notify.status) or '?'})"
    return None


@dataclass(frozen=True)
class Options:
    """What every run of the sweep shares."""

    config: Path
    load: int
    circuits: int | None
    time_limit_s: float
    startup_s: float
    record: bool
    #: ``(stop_s, every_s)``: SIGSTOP the simulator for stop_s every every_s (see Pauser).
    stall: tuple[float, float] | None = None


def _overrides(seed: int, opts: Options, directory: Path) -> dict[str, Any]:
    data = tomllib.loads(opts.config.read_text(encoding="utf-8"))
    more: dict[str, Any] = variants.start_overrides(seed, data) | {"app.start": "operator"}
    if opts.circuits is not None:
        more["mission.circuits_per_depth"] = opts.circuits
    if opts.record:
        more["ops.recording.enabled"] = True
        more["ops.recording.directory"] = str(directory / "recording")
        more["ops.recording.topics"] = RECORDED_TOPICS
        # the bench config switches the sim-only truth off; the analysis needs it (the app
        # only records it: nothing in the control path reads it)
        more["sim.endpoints.autopilot.ground_truth"] = True
    return more


def run_seed(seed: int, opts: Options, directory: Path) -> RunResult:
    """One whole run in ``directory`` (config, logs and recording stay there)."""
    result = RunResult(seed, opts.load)
    recording = directory / "recording"
    for old in [*recording.glob("*.mcap"), *recording.glob("*.mcap.part")]:
        old.unlink()  # a kept directory run again: only this run's segments count
    config = bench_config(opts.config, directory, _overrides(seed, opts, directory))
    notify = NotifyListener(directory / "notify.sock")
    env = {
        **os.environ,
        "NOTIFY_SOCKET": str(directory / "notify.sock"),
        "WATCHDOG_USEC": str(int(WATCHDOG_S * 1e6)),
        "RUNTIME_DIRECTORY": str(directory / "run"),
    }
    try:
        with (
            Children() as children,
            (directory / "sim.log").open("wb") as sim_log,
            (directory / "app.log").open("wb") as app_log,
        ):
            busy = [
                children.start(f"load{i}", [sys.executable, "-c", BUSY_LOOP])
                for i in range(opts.load)
            ]
            sim = children.start(
                "sim", rovapp_argv("sim", "--config", str(config)), stdout=sim_log, stderr=sim_log
            )
            app = children.start(
                "app", rovapp_argv("run", "--config", str(config)), stderr=app_log, env=env
            )
            procs = {"sim": sim, "app": app}
            sock = directory / "status.sock"
            if _wait_idle(notify, procs, result, opts.startup_s) and _start(
                sock, procs, result, opts.startup_s
            ):
                watched = [*busy, app, sim]
                cpu0, host0, t0 = _cpu(watched), host_cpu_ticks(), time.monotonic()
                pauser = None if opts.stall is None else Pauser(sim.pid, *opts.stall)
                try:
                    state = _mission_end(notify, procs, result, opts.time_limit_s, pauser)
                finally:
                    if pauser is not None:
                        pauser.resume()
                        result.notes.append(
                            f"simulator stopped {pauser.stops}x for {pauser.stop_s:g} s"
                        )
                cpu1, host1, t1 = _cpu(watched), host_cpu_ticks(), time.monotonic()
                result.host_busy = host_busy_share(host0, host1)
                result.wall_s = t1 - t0
                shares = _shares(cpu0, cpu1, t1 - t0)
                if len(shares) == len(watched):
                    result.load_cpu, result.app_cpu, result.sim_cpu = shares[:-2], *shares[-2:]
                try:
                    answer = query_status(sock, 5.0)
                except (OSError, ValueError):  # the app is gone: _alive said so
                    answer = {}
                mission = answer.get("mission") or {}
                result.circuits = (
                    f"{mission.get('circuits_completed')}/{mission.get('circuits_planned')}"
                )
                if state is not None:
                    result.result = outcome(state, answer)
                result.watchdog_gap_s = notify.longest_ping_gap(t0, t1)
        result.notes += [
            f"{s.name} {s.how} ({s.returncode})" for s in children.stopped if s.how == "killed"
        ]
    finally:
        notify.close()
    _analyse(result, directory, config, opts)
    return result


def _analyse(result: RunResult, directory: Path, config: Path, opts: Options) -> None:
    lines = (directory / "app.log").read_text(encoding="utf-8", errors="replace").splitlines()
    events = journal_events(lines)
    result.failsafes = journal_failsafes(events)
    for e in events:
        if e.get("event") == "recording_stopped" and (e.get("dropped") or e.get("bus_dropped")):
            result.notes.append(f"recording dropped {e.get('dropped')}+{e.get('bus_dropped')}")
    if not opts.record:
        return
    messages = read_segments(directory / "recording")
    since = run_started_at(messages)
    if since is None:
        return
    safety = load_config(config).root.safety
    thrusters = safety.thrusters
    if thrusters.enabled:
        result.margins = replay_thrusters(messages, thrusters, since)
        fired = [f for f in result.failsafes if f.fault == "thruster_fault"]
        replayed = result.margins.detected
        if bool(fired) != (replayed is not None) or (
            fired and replayed is not None and fired[0].detail != replayed[1]
        ):
            result.notes.append(f"replay disagrees: journal {fired[:1]}, replay {replayed}")
    result.jitter = arrival_jitter(messages, since)
    result.walls = wall_truth(messages, since, safety.wall_hold_s + _WALL_WINDOW_PAD_S)


def parse_stall(text: str) -> tuple[float, float]:
    """``--stall-sim S/P``: stop for S seconds every P seconds, 0 < S < P."""
    try:
        stop, every = (float(v) for v in text.split("/"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: want S/P, e.g. 0.5/10") from None
    if not 0 < stop < every:
        raise argparse.ArgumentTypeError(f"{text!r}: want 0 < S < P")
    return stop, every


def parse_args(argv: Sequence[str] | None = None) -> argparse.Namespace:
    """The command line (see ``--help``)."""
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    parser = argparse.ArgumentParser(
        prog="python -m rovapp.demo.loaded_false_alarms",
        description=(
            "Fault-free missions of the service (rovapp run) against rovapp sim in real time, "
            "optionally next to busy-loop processes: one row per seed with the result, the "
            "failsafes raised, the dead-thruster detector's margins and the measured timing "
            "jitter. Exit 0: every run completed without a failsafe; 1: a failsafe; 3: no "
            "failsafe but a run did not complete; 2: bad arguments or config."
        ),
    )
    parser.add_argument(
        "--seeds",
        type=parse_seeds,
        required=True,
        metavar="SEEDS",
        help="start seeds: 0-5 or 1,4,7",
    )
    parser.add_argument(
        "--load",
        type=int,
        default=cores or 1,
        metavar="N",
        help=f"busy-loop processes, at this harness's nice level (default: one per core, {cores})",
    )
    parser.add_argument(
        "--circuits",
        type=int,
        default=1,
        metavar="K",
        help="[mission] circuits_per_depth (default 1: the shortest mission the config allows)",
    )
    parser.add_argument(
        "--time-limit",
        type=float,
        default=900.0,
        metavar="S",
        help="give up on a mission after S wall seconds (default 900)",
    )
    parser.add_argument(
        "--startup-limit",
        type=float,
        default=120.0,
        metavar="S",
        help="give up on a start-up (idle, START accepted) after S seconds (default 120)",
    )
    parser.add_argument(
        "--stall-sim",
        type=parse_stall,
        default=None,
        metavar="S/P",
        help="also stop the simulator (SIGSTOP) for S seconds every P seconds of the mission:"
        " the stalls a busy host can cause, on a schedule (default: none)",
    )
    parser.add_argument(
        "--no-recording",
        action="store_true",
        help="do not record (no margins, no jitter; the app does a little less)",
    )
    parser.add_argument(
        "--keep",
        type=Path,
        default=None,
        metavar="DIR",
        help="keep each run's config, logs and recording in DIR/seed-N",
    )
    parser.add_argument(
        "--config",
        type=Path,
        default=Path("config.toml"),
        help="base config (default config.toml); the ports, the start seed, the circuits and"
        " the recording are set over it",
    )
    args = parser.parse_args(argv)
    if args.load < 0 or args.circuits < 1 or args.time_limit <= 0 or args.startup_limit <= 0:
        parser.error("--load must be >= 0, --circuits >= 1, the limits > 0")
    return args


def code_version() -> str:
    """The code the children run: ``git describe`` of this checkout, else the version.

    The installed distribution's version can name another checkout (an editable install
    used through ``PYTHONPATH``), so the checkout is asked first.
    """
    root = Path(__file__).resolve().parents[2]
    try:
        done = subprocess.run(
            ["git", "-C", str(root), "describe", "--always", "--dirty"],
            capture_output=True,
            text=True,
            timeout=10,
            check=False,
        )
    except OSError:
        done = None
    if done is not None and done.returncode == 0 and done.stdout.strip():
        return f"git {done.stdout.strip()}"
    return __version__


def main(argv: Sequence[str] | None = None) -> int:
    """Run the sweep; print the table row by row and a summary (exit status: module doc)."""
    args = parse_args(argv)
    try:
        load_config(args.config)
    except ConfigError as exc:
        print(f"rovapp: error: {exc}", file=sys.stderr)
        return 2
    if args.keep is not None:
        longest = args.keep.resolve() / f"seed-{max(args.seeds)}" / "status.sock"
        if len(str(longest)) > _SOCKET_PATH_MAX:
            print(f"rovapp: error: --keep {args.keep}: too deep for a unix socket", file=sys.stderr)
            return 2
    opts = Options(
        args.config.resolve(),
        args.load,
        args.circuits,
        args.time_limit,
        args.startup_limit,
        not args.no_recording,
        args.stall_sim,
    )
    for sig in (signal.SIGTERM, signal.SIGHUP):
        signal.signal(sig, _on_signal)
    print(
        f"rovapp {code_version()}, {os.cpu_count()} cores, nice"
        f" {os.getpriority(os.PRIO_PROCESS, 0)}, {len(args.seeds)} seeds, load {args.load},"
        f" {args.circuits} circuit(s) per depth"
        + (
            ""
            if args.stall_sim is None
            else ", simulator stopped {:g} s every {:g} s".format(*args.stall_sim)
        ),
        flush=True,
    )
    print(HEADER, flush=True)
    results: list[RunResult] = []
    try:
        for seed in args.seeds:
            if args.keep is not None:
                directory = args.keep / f"seed-{seed}"
                directory.mkdir(parents=True, exist_ok=True)
                results.append(run_seed(seed, opts, directory.resolve()))
            else:
                with tempfile.TemporaryDirectory(prefix="rovapp-load-") as tmp:
                    results.append(run_seed(seed, opts, Path(tmp)))
            print(format_row(results[-1]), flush=True)
            for note in [*results[-1].notes, *wall_notes(results[-1])]:
                print(f"  seed {seed}: {note}", flush=True)
    except KeyboardInterrupt:
        print(
            f"interrupted after {len(results)} runs; every child process was stopped",
            file=sys.stderr,
        )
        return 130
    raised = [r.seed for r in results if r.raised]
    incomplete = [r.seed for r in results if not r.completed]
    print(
        f"{len(results)} runs, load {args.load}: failsafes in seeds {raised or 'none'};"
        f" not completed: {incomplete or 'none'}"
    )
    return exit_status(results)


if __name__ == "__main__":
    raise SystemExit(main())
