"""The failsafe scenarios: a fault schedule, the expected reaction, and its measurement.

Shared by ``tests/faults`` (one scenario per test) and ``bench/failsafe_table.py`` (all of them,
writing ``docs/failsafes.md`` with :mod:`rovapp.demo.failsafe_doc`). Each scenario runs the
full app against the simulator in lockstep (:func:`rovapp.demo.lockstep.run_lockstep`),
injects its faults on the sim side (:mod:`rovapp.sim.faults`; for *wall too close*, a sideways
push onto the followed wall, with the shipped ``[safety]`` policy) and samples what the
**simulated autopilot received** every :data:`STEP_S`: its RC channels, armed state and mode.
The reaction time is measured from the fault's onset (for the wall: the first sample where the
simulator's true sonar-to-wall distance is below ``[safety] min_wall_distance_m``) to the first
sample showing the expected reaction.

``python -m rovapp.demo.fault_scenarios --false-alarms 0-9`` runs whole fault-free missions
(seeded starts) and counts the failsafe events they raise, per kind (the false-alarm figures of
the thruster detector and of the wall check).
"""

from __future__ import annotations

import argparse
import asyncio
import math
import tomllib
from collections import Counter
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from rovapp.config import parse_config
from rovapp.demo import variants
from rovapp.demo.lockstep import run_lockstep
from rovapp.logs import configure_logging
from rovapp.safety.config import SafetyConfig
from rovapp.safety.supervisor import SafetySupervisor
from rovapp.sim.faults import Fault, FaultInjector

__all__ = [
    "SCENARIOS",
    "STEP_S",
    "Expect",
    "Sample",
    "Scenario",
    "ScenarioResult",
    "false_alarm_run",
    "main",
    "parse_seeds",
    "run_scenario",
    "scenario",
]

#: Sampling period of what the autopilot received, s (the output stage sends at 20 Hz).
STEP_S = 0.05
NEUTRAL = 1500
#: RC channels the output stage drives: throttle 3, yaw 4, forward 5, lateral 6 (0-based).
DRIVEN = (2, 3, 4, 5)
#: Fault onset: the mission is under way (scanning for the nearest wall).
ONSET_S = 20.0

Expect = Literal["none", "hold_resume", "neutral", "surface", "disarm", "autopilot_neutral"]


@dataclass(frozen=True, slots=True)
class Sample:
    """What the simulated autopilot had at one instant."""

    t: float
    channels: tuple[int, ...]
    armed: bool
    mode: int
    wall_m: float = math.nan  # simulator truth: sonar to the followed wall


@dataclass(frozen=True)
class Scenario:
    """One fault scenario and what must happen.

    Attributes:
        name: short id (test id, table row).
        description: the fault in words.
        faults: the schedule.
        expect: the reaction the autopilot must see (see :func:`_reacted`).
        bound_s: longest allowed onset-to-reaction time (detection delay + policy maximum).
        overrides: dotted config overrides (``variants.apply``) for this scenario.
        run_s: simulated time to run.
        fault: the failsafe event kind the supervisor must log (``None``: must log nothing).
        closer_than_m: no injected fault: the onset is the first sample where the true
            sonar-to-wall distance is below this (the ``wall_too_close`` scenario).
    """

    name: str
    description: str
    faults: tuple[Fault, ...]
    expect: Expect
    bound_s: float
    fault: str | None
    overrides: Mapping[str, Any] = field(default_factory=dict)
    run_s: float = ONSET_S + 15.0
    closer_than_m: float | None = None


@dataclass
class ScenarioResult:
    """The outcome of one scenario run."""

    scenario: Scenario
    reaction_s: float | None
    passed: bool
    detail: str
    events: list[Any]
    samples: list[Sample]

    @property
    def expected(self) -> str:
        """The expected reaction in words (table column)."""
        return _EXPECT_TEXT[self.scenario.expect]


_EXPECT_TEXT: dict[str, str] = {
    "none": "no failsafe, mission continues",
    "hold_resume": "pause and hold (neutral), resume after the gap",
    "neutral": "neutral while the fault lasts",
    "surface": "mission aborted, climb to the surface",
    "disarm": "neutral, disarmed, mission aborted",
    "autopilot_neutral": "ArduSub RC-override timeout: neutral (pilot failsafe: disarm)",
}


def _neutral(s: Sample) -> bool:
    return all(s.channels[i] == NEUTRAL for i in DRIVEN)


def _surfacing(s: Sample) -> bool:
    return s.channels[2] > NEUTRAL and s.channels[4] == NEUTRAL and s.channels[5] == NEUTRAL


_LATCHES = ("abort", "surface", "disarm")


def _latched(events: Sequence[Any]) -> bool:
    return any(e.active and e.reaction in _LATCHES for e in events)


def _first(samples: Sequence[Sample], t0: float, ok: Callable[[Sample], bool]) -> float | None:
    for s in samples:
        if s.t >= t0 and ok(s):
            return s.t - t0
    return None


def _check(
    sc: Scenario, samples: Sequence[Sample], events: Sequence[Any]
) -> tuple[float | None, bool, str]:
    if sc.closer_than_m is not None:
        limit = sc.closer_than_m
        close = [s.t for s in samples if s.wall_m < limit]
        if not close:
            return None, False, f"the vehicle never came closer than {limit} m to a wall"
        onset, end = close[0], math.inf
    else:
        onset = min(f.start_s for f in sc.faults)
        end = max(f.end_s for f in sc.faults)
    kinds = {e.fault for e in events if e.active}
    before = [s for s in samples if onset - 5.0 <= s.t < onset]
    if not any(not _neutral(s) for s in before):
        return None, False, "vehicle was not under way before the fault"
    if sc.fault is None:
        targets = {f.target for f in sc.faults}
        caused = sorted({e.fault for e in events if e.active and e.source in targets})
        ok = not caused and not _latched(events)
        return None, ok, "no failsafe event" if ok else f"unexpected failsafes {caused}"
    if sc.fault not in kinds:
        return None, False, f"supervisor did not report {sc.fault} (saw {sorted(kinds)})"
    if sc.expect == "disarm":
        t = _first(samples, onset, lambda s: not s.armed)
        after = [s for s in samples if t is not None and s.t >= onset + t]
        # Disarmed by the autopilot itself, frames already in flight may still carry sticks
        # (harmless while disarmed); from the reaction bound on everything must be neutral.
        settled = [s for s in after if s.t >= onset + sc.bound_s]
        stays = all(not s.armed for s in after) and all(_neutral(s) for s in settled)
        ok = t is not None and t <= sc.bound_s and stays
        return t, ok, "disarmed, neutral and stays so" if ok else "not disarmed in time / rearmed"
    if sc.expect == "surface":
        t = _first(samples, onset, _surfacing)
        return t, t is not None and t <= sc.bound_s, "climbing with no lateral thrust"
    if sc.expect == "autopilot_neutral":
        t = _first(samples, onset, _neutral)
        # FS_PILOT_INPUT = 2 (the emulator's default, as ArduSub's): disarm once no pilot input
        # arrived for FS_PILOT_TIMEOUT (3 s), within a frame or two of the override timing out.
        t_off = _first(samples, onset, lambda s: not s.armed)
        ok = t is not None and t <= sc.bound_s and t_off is not None and t_off <= sc.bound_s + 0.5
        off = "never" if t_off is None else f"after {t_off:.2f} s"
        return t, ok, f"neutral at the autopilot, disarmed by its pilot failsafe {off}"
    t = _first(samples, onset, _neutral)
    if t is None or t > sc.bound_s:
        return t, False, "no neutral in time"
    # A hold that ends in an abort (hold_timeout) hands over to the mission's surfacing.
    latched_at = min((e.stamp for e in events if e.active and e.reaction in _LATCHES), default=end)
    # Neutral from the later of the first neutral frame and the supervisor's reaction: a
    # frame that happens to be neutral before the fault is detected is not the reaction.
    reacted = min((e.stamp for e in events if e.active and e.fault == sc.fault), default=onset)
    settle = _first(samples, reacted, _neutral)
    start = max(onset + t, reacted + (settle or 0.0))
    held = [s for s in samples if start <= s.t < min(end, latched_at, sc.run_s) - STEP_S]
    if not all(_neutral(s) for s in held):
        return t, False, "not neutral for the whole fault"
    if sc.expect == "hold_resume":
        resumed = _first(samples, end, lambda s: not _neutral(s))
        if resumed is None:
            return t, False, "mission did not resume after the gap"
        return t, True, f"resumed {resumed:.2f} s after the gap"
    return t, True, "neutral while the fault lasted"


async def run_scenario(
    sc: Scenario, data: Mapping[str, Any], *, start_seed: int = 2
) -> ScenarioResult:
    """Run ``sc`` on the raw config ``data`` (the shipped ``config.toml``), seeded and lockstep.

    ``start_seed`` picks the start pose and noise (as ``rovapp demo --seed``); the table in
    ``docs/failsafes.md`` uses the default.
    """
    more = variants.start_overrides(start_seed, data) | dict(sc.overrides)
    loaded = parse_config(variants.apply(data, more), "config.toml")
    injector = FaultInjector(sc.faults, seed=7)
    samples: list[Sample] = []

    def on_step(now: float, runner: Any, app: Any) -> None:
        injector.step(now, runner, app)
        ap = runner.autopilot
        wall = runner.sim.truth().wall_distance_m if sc.closer_than_m is not None else math.nan
        samples.append(Sample(now, tuple(ap.channels(now)), bool(ap.armed), int(ap.mode), wall))

    result = await run_lockstep(loaded, max_sim_s=sc.run_s, step_s=STEP_S, on_step=on_step)
    supervisor = next(s for s in result.app.parts.control if isinstance(s, SafetySupervisor))
    events = list(supervisor.events)
    # After the app ended the autopilot's own timeouts still act on what it last received.
    last = samples[-1].t if samples else 0.0
    ap = result.runner.autopilot
    t = last
    while t < sc.run_s:
        t += STEP_S
        samples.append(Sample(t, tuple(ap.channels(t)), bool(ap.armed), int(ap.mode)))
    reaction, passed, detail = _check(sc, samples, events)
    return ScenarioResult(sc, reaction, passed, detail, events, samples)


def _sensor(name: str, kind: str, duration: float, what: str, **kw: Any) -> Scenario:
    return Scenario(
        name=f"{name}_{kind}_{duration:g}s".replace(".", "p"),
        description=f"{name}: {what} for {duration:g} s",
        faults=(Fault(kind, name, ONSET_S, duration),),  # type: ignore[arg-type]
        **kw,
    )


_STALE = {"ping1d": 2.0, "sonar": 2.0, "heading": 1.0, "depth": 1.0}  # [safety.sensors.*]
_REACT = 0.5  # [safety.reactions.*] max_reaction_s
_LOST = 10.0  # [safety] sensor_lost_s
# [safety.thrusters]: the roll builds in about 1 s, then roll_hold_s; + ATTITUDE period.
_ROLL_BOUND = 1.0 + 2.0 + 0.1 + _REACT
# A dead horizontal shows only in turns: the mission's next turns (corners or scan) plus
# yaw_samples turn samples at the SERVO_OUTPUT_RAW rate (5 Hz). Since the emulator's yaw loop
# integrates as ArduSub's does (it makes up most of the lost authority) and the wall failsafe
# pauses the drifting vehicle at corners, few turns qualify: detection took up to ~150 s in
# the 2026-12-21 runs, where it took one corner before (a gap, see docs/failsafes.md).
_TURN_BOUND = 170.0
# The wall scenario runs the shipped policy (config.toml's [safety] is SafetyConfig's defaults):
_WALL_M = SafetyConfig().min_wall_distance_m  # its onset
_WALL_HOLD = SafetyConfig().wall_hold_s
# wall_hold_s, one sonar sector sweep (about 1 s) and the reaction.
_WALL_BOUND = _WALL_HOLD + 1.0 + _REACT

#: Every scenario of issue 8, in table order.
SCENARIOS: tuple[Scenario, ...] = (
    *(
        _sensor(n, "mute", 0.5, "silent", expect="none", bound_s=0.0, fault=None)
        for n in ("ping1d", "sonar", "heading", "depth")
    ),
    *(
        _sensor(
            n,
            "mute",
            3.0,
            "silent",
            expect="hold_resume",
            bound_s=_STALE[n] + _REACT,
            fault="sensor_stale",
        )
        for n in ("ping1d", "sonar", "heading", "depth")
    ),
    *(
        _sensor(
            n,
            "mute",
            30.0,
            "silent",
            expect="surface",
            bound_s=_STALE[n] + _LOST + _REACT,
            fault="sensor_lost",
            run_s=ONSET_S + 15.0,
        )
        for n in ("ping1d", "heading", "depth")
    ),
    _sensor(
        "ping1d",
        "stick",
        30.0,
        "stuck value",
        expect="neutral",
        bound_s=3.0 + _REACT,
        fault="sensor_stuck",
        overrides={"safety.sensors.ping1d.stuck_s": 3.0},
        run_s=ONSET_S + 8.0,
    ),
    _sensor(
        "heading",
        "nan",
        3.0,
        "NaN values",
        expect="hold_resume",
        bound_s=1.0 + _REACT,
        fault="sensor_stale",
    ),
    _sensor(
        "depth",
        "out_of_range",
        3.0,
        "out-of-range values",
        expect="hold_resume",
        bound_s=1.0 + _REACT,
        fault="sensor_stale",
    ),
    _sensor(
        "ping1d",
        "out_of_range",
        3.0,
        "out-of-range values",
        expect="hold_resume",
        bound_s=2.0 + _REACT,
        fault="sensor_stale",
    ),
    _sensor("ping1d", "noise", 3.0, "noise burst", expect="none", bound_s=0.0, fault=None),
    _sensor(
        "ping1d",
        "corrupt",
        3.0,
        "corrupted bytes",
        expect="hold_resume",
        bound_s=2.0 + _REACT,
        fault="sensor_stale",
    ),
    _sensor(
        "sonar",
        "corrupt",
        3.0,
        "corrupted bytes",
        expect="hold_resume",
        bound_s=2.0 + _REACT,
        fault="sensor_stale",
    ),
    Scenario(
        "mavlink_link_down_10s",
        "MAVLink link cut both ways for 10 s, then restored",
        (Fault("link_down", "mavlink", ONSET_S, 10.0),),
        expect="autopilot_neutral",
        bound_s=3.0 + 0.1,  # RC_OVERRIDE_TIME: nothing we send arrives any more
        fault="link_lost",
    ),
    Scenario(
        "autopilot_reboot_1s",
        "autopilot reboots: 1 s heartbeat gap, back in MANUAL, disarmed",
        (Fault("reboot", "autopilot", ONSET_S, 1.0),),
        expect="disarm",
        bound_s=1.0 + 1.0 + _REACT,  # gap + first HEARTBEAT (1 Hz) + reaction
        fault="autopilot_reset",
    ),
    Scenario(
        "leak",
        "leak sensor reports water (SYS_STATUS)",
        (Fault("leak", "autopilot", ONSET_S),),
        expect="surface",
        bound_s=1.0 + _REACT,  # SYS_STATUS streams at 1 Hz
        fault="leak",
    ),
    Scenario(
        "depth_limit",
        "depth reads 3.5 m more (an unplanned descent) past the 3 m limit",
        (Fault("offset", "depth", ONSET_S),),
        expect="surface",
        bound_s=0.1 + _REACT,  # SCALED_PRESSURE2 streams at 10 Hz
        fault="depth_limit",
    ),
    *(
        Scenario(
            f"thruster{n}_dead",
            f"thruster {n} ({where}) dead: its PWM held at neutral on the sim side",
            (Fault("dead_thruster", f"thruster{n}", ONSET_S),),
            expect="disarm",
            bound_s=bound,
            fault="thruster_fault",
            run_s=ONSET_S + run,
        )
        for n, where, bound, run in (
            (1, "horizontal, front starboard", _TURN_BOUND, 200.0),
            (3, "horizontal, rear starboard", _TURN_BOUND, 200.0),
            (5, "vertical, starboard", _ROLL_BOUND, 10.0),
            (6, "vertical, port", _ROLL_BOUND, 10.0),
        )
    ),
    Scenario(
        "wall_too_close",
        "vehicle pushed to port, onto the followed wall (lateral thrust added on the sim side)",
        (Fault("push", "port", ONSET_S),),
        expect="neutral",
        bound_s=_WALL_BOUND,
        fault="wall_too_close",
        # The shipped policy, no overrides (the onset below must match it).
        run_s=ONSET_S + 20.0,
        closer_than_m=_WALL_M,
    ),
)


def scenario(name: str) -> Scenario:
    """The scenario called ``name``.

    Raises:
        KeyError: no such scenario.
    """
    for sc in SCENARIOS:
        if sc.name == name:
            return sc
    raise KeyError(name)


async def false_alarm_run(
    data: Mapping[str, Any],
    seed: int,
    *,
    circuits: int | None = None,
    controller: str = "it2",
    noise: float = 1.0,
    obstacle: bool = False,
    max_sim_s: float = 3600.0,
) -> tuple[Counter[str], dict[str, Any]]:
    """One whole fault-free mission from seeded start ``seed``: failsafe activations by kind.

    Args:
        data: the raw config (the shipped ``config.toml``).
        seed: start pose and noise seed (as ``rovapp demo --seed``).
        circuits: ``[mission] circuits_per_depth`` instead of the config's (soak-like runs).
        controller: ``it2`` (the config's), ``t1`` or ``pid`` (as ``rovapp demo --compare``).
        noise: every sensor's noise scaled by this (as ``--compare``'s noise levels).
        obstacle: the ``rovapp demo --obstacle`` variant (a box on the path, avoided).
        max_sim_s: simulated-time cap.

    Returns:
        The count of every failsafe that became active, and the demo summary (with the
        thruster detector's margins: ``turn_samples``, ``lowest_authority``,
        ``highest_roll_s``).
    """
    if obstacle:
        data = variants.apply(data, variants.obstacle_overrides(data))
    more = variants.start_overrides(seed, data)
    if controller != "it2":
        more |= variants.controller_overrides(controller, data)
    if noise != 1.0:
        more |= variants.noise_overrides(noise, data)
    if circuits is not None:
        more["mission.circuits_per_depth"] = circuits
    loaded = parse_config(variants.apply(data, more), "config.toml")
    result = await run_lockstep(loaded, max_sim_s=max_sim_s, step_s=1.0)
    supervisor = next(s for s in result.app.parts.control if isinstance(s, SafetySupervisor))
    summary = dict(result.summary)
    watch = supervisor.thrusters
    if watch is not None:
        summary["turn_samples"] = watch.turn_samples
        summary["lowest_authority"] = round(watch.lowest_authority, 3)
        summary["highest_roll_s"] = round(watch.highest_roll_s, 2)
    return Counter(e.fault for e in supervisor.events if e.active), summary


def parse_seeds(text: str) -> list[int]:
    """Seeds on a command line: a range ``0-9`` or a list ``1,4,7``."""
    if "-" in text:
        lo, hi = text.split("-", 1)
        return list(range(int(lo), int(hi) + 1))
    return [int(s) for s in text.split(",")]


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m rovapp.demo.fault_scenarios --false-alarms 0-9 [--circuits N] [...]``."""
    parser = argparse.ArgumentParser(
        prog="python -m rovapp.demo.fault_scenarios",
        description="Whole fault-free missions: count the failsafes they raise (false alarms).",
    )
    parser.add_argument("--false-alarms", type=parse_seeds, required=True, metavar="SEEDS")
    parser.add_argument("--circuits", type=int, default=None, help="circuits per depth")
    parser.add_argument("--controller", choices=variants.CONTROLLER_KINDS, default="it2")
    parser.add_argument("--noise", type=float, default=1.0, help="sensor noise scale")
    parser.add_argument("--obstacle", action="store_true", help="the obstacle variant")
    parser.add_argument("--config", type=Path, default=Path("config.toml"))
    args = parser.parse_args(argv)
    configure_logging("warning")  # results on standard output, warnings on standard error
    data = tomllib.loads(args.config.read_text(encoding="utf-8"))
    total: Counter[str] = Counter()
    sim_s = 0.0
    for seed in args.false_alarms:
        counts, summary = asyncio.run(
            false_alarm_run(
                data,
                seed,
                circuits=args.circuits,
                controller=args.controller,
                noise=args.noise,
                obstacle=args.obstacle,
            )
        )
        total += counts
        sim_s += float(summary.get("sim_time_s", 0.0))
        print(
            f"seed {seed}: {summary.get('sim_time_s')} s simulated, circuits"
            f" {summary.get('circuits_completed')}/{summary.get('circuits_planned')},"
            f" collisions {summary.get('collisions')}, failsafes {dict(counts) or 'none'};"
            f" thruster detector: {summary.get('turn_samples')} turn samples, lowest median"
            f" yaw authority {summary.get('lowest_authority')}, longest roll count"
            f" {summary.get('highest_roll_s')} s",
            flush=True,
        )
    print(
        f"{len(args.false_alarms)} runs, {sim_s:.0f} s simulated:"
        f" thruster_fault {total['thruster_fault']}, wall_too_close {total['wall_too_close']},"
        f" all failsafes {dict(total) or 'none'}"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
