"""The failsafe scenarios: a fault schedule, the expected reaction, and its measurement.

Shared by ``tests/faults`` (one scenario per test) and ``bench/failsafe_table.py`` (all of them,
writing ``docs/failsafes.md``). Each scenario runs the full app against the simulator in
lockstep (:func:`rovapp.demo.lockstep.run_lockstep`), injects its faults on the sim side
(:mod:`rovapp.sim.faults`) and samples what the **simulated autopilot received** every
:data:`STEP_S`: its RC channels, armed state and mode. The reaction time is measured from the
fault's onset to the first sample showing the expected reaction.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

from rovapp.config import parse_config
from rovapp.demo import variants
from rovapp.demo.lockstep import run_lockstep
from rovapp.safety.supervisor import SafetySupervisor
from rovapp.sim.faults import Fault, FaultInjector

__all__ = [
    "SCENARIOS",
    "STEP_S",
    "Expect",
    "Sample",
    "Scenario",
    "ScenarioResult",
    "format_table",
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
    """

    name: str
    description: str
    faults: tuple[Fault, ...]
    expect: Expect
    bound_s: float
    fault: str | None
    overrides: Mapping[str, Any] = field(default_factory=dict)
    run_s: float = ONSET_S + 15.0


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


def _latched(events: Sequence[Any]) -> bool:
    return any(e.active and e.reaction in ("abort", "surface", "disarm") for e in events)


def _first(samples: Sequence[Sample], t0: float, ok: Callable[[Sample], bool]) -> float | None:
    for s in samples:
        if s.t >= t0 and ok(s):
            return s.t - t0
    return None


def _check(
    sc: Scenario, samples: Sequence[Sample], events: Sequence[Any]
) -> tuple[float | None, bool, str]:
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
    held = [s for s in samples if onset + t <= s.t < min(end, sc.run_s) - STEP_S]
    if not all(_neutral(s) for s in held):
        return t, False, "not neutral for the whole fault"
    if sc.expect == "hold_resume":
        resumed = _first(samples, end, lambda s: not _neutral(s))
        if resumed is None:
            return t, False, "mission did not resume after the gap"
        return t, True, f"resumed {resumed:.2f} s after the gap"
    return t, True, "neutral while the fault lasted"


async def run_scenario(sc: Scenario, data: Mapping[str, Any]) -> ScenarioResult:
    """Run ``sc`` on the raw config ``data`` (the shipped ``config.toml``), seeded and lockstep."""
    more = variants.start_overrides(2, data) | dict(sc.overrides)
    loaded = parse_config(variants.apply(data, more), "config.toml")
    injector = FaultInjector(sc.faults, seed=7)
    samples: list[Sample] = []

    def on_step(now: float, runner: Any, app: Any) -> None:
        injector.step(now, runner, app)
        ap = runner.autopilot
        samples.append(Sample(now, tuple(ap.channels(now)), bool(ap.armed), int(ap.mode)))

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


def format_table(results: Sequence[ScenarioResult]) -> str:
    """``docs/failsafes.md``: scenario → expected reaction → measured time → pass."""
    lines = [
        "# Failsafe scenarios",
        "",
        "Generated by the fault tests (`pytest tests/faults`) or `python bench/failsafe_table.py`;",
        "do not edit by hand. Each row is one seeded lockstep run of the full app against the",
        "simulator (`rovapp/sim/fault_scenarios.py`); the reaction time is measured on what the",
        f"simulated autopilot received (sampled every {STEP_S * 1000:.0f} ms), from the fault's",
        "onset; the bound is the detection delay of the `[safety]` policy plus its",
        "`max_reaction_s`.",
        "",
        "| scenario | fault | expected reaction | failsafe logged | measured reaction | bound"
        " | pass |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in results:
        sc = r.scenario
        measured = "-" if r.reaction_s is None else f"{r.reaction_s:.2f} s"
        bound = "-" if sc.expect == "none" else f"{sc.bound_s:.2f} s"
        logged = sorted({e.fault for e in r.events if e.active})
        lines.append(
            f"| `{sc.name}` | {sc.description} | {r.expected} | {', '.join(logged) or '-'} "
            f"| {measured} | {bound} | {'pass' if r.passed else 'FAIL: ' + r.detail} |"
        )
    lines += [
        "",
        "Not in this table: *wall closer than the safety distance* is tested on bus messages only",
        "(`tests/faults/test_supervisor.py`: the simulator cannot move a wall mid-run), and a",
        "*dead thruster* can be injected (`Fault('dead_thruster', 'thruster3', ...)`) but has no",
        "detector yet. Other failsafes in the rows above (e.g. `wall_too_close` while holding near",
        "a wall) are the vehicle drifting while it holds, reported as they happened.",
    ]
    return "\n".join(lines) + "\n"
