"""The wall-clock false-alarm sweep's table: one :class:`RunResult` per run, as markdown.

Shared by :mod:`rovapp.demo.loaded_false_alarms` (which fills the results) and its tests.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

from rovapp.demo.run_journal import ArrivalJitter, JournalFailsafe, ThrusterMargins, WallTruth

__all__ = ["HEADER", "RunResult", "exit_status", "format_row", "outcome", "wall_notes"]

HEADER = (
    "| seed | load | result | mission wall s | circuits | failsafes | turn samples"
    " | lowest yaw authority | longest roll s | ATTITUDE late p50/p99/max ms"
    " | longest ATTITUDE period ms | longest watchdog gap s | CPU: each load / app / sim"
    " | host busy | true wall m at wall_too_close |\n"
    "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"
)


@dataclass
class RunResult:
    """One seed's run (a row of the table)."""

    seed: int
    load: int
    result: str = "error"  # completed | failsafe ... | timeout | aborted: ... | error: ...
    wall_s: float | None = None  # from START accepted to the end
    circuits: str = "-"
    failsafes: list[JournalFailsafe] = field(default_factory=list)
    margins: ThrusterMargins | None = None
    jitter: ArrivalJitter | None = None
    walls: WallTruth | None = None  # the simulator's ground truth of the wall distance
    watchdog_gap_s: float | None = None
    load_cpu: list[float] = field(default_factory=list)  # each busy loop, share of one core
    app_cpu: float | None = None
    sim_cpu: float | None = None
    host_busy: float | None = None  # the whole host: share of all its cores that was busy
    notes: list[str] = field(default_factory=list)

    @property
    def raised(self) -> bool:
        """A failsafe became active during the run."""
        return bool(self.failsafes)

    @property
    def completed(self) -> bool:
        """The mission finished by itself, every circuit done."""
        return self.result == "completed"


def _f(value: float | None, digits: int = 1) -> str:
    return "-" if value is None or math.isnan(value) else f"{value:.{digits}f}"


def _episodes(walls: WallTruth | None) -> str:
    """The closest true distance before each ``wall_too_close``; "none"; "-" without truth."""
    if walls is None:
        return "-"
    return ", ".join(_f(e.true_closest_m, 2) for e in walls.episodes) or "none"


def format_row(r: RunResult) -> str:
    """``r`` as one markdown table row (see :data:`HEADER`)."""
    kinds: dict[str, int] = {}
    for f in r.failsafes:
        kinds[f.fault] = kinds.get(f.fault, 0) + 1
    fs = ", ".join(f"{k} {n}" for k, n in sorted(kinds.items())) or "none"
    m = None if r.margins is None else r.margins.check
    lowest = None if m is None else m.lowest_yaw_authority
    authority = "-" if lowest is None else f"{lowest:.3f}"
    j = r.jitter
    late = "-" if j is None else f"{j.p50_ms:.1f}/{j.p99_ms:.1f}/{j.max_ms:.0f}"
    loads = "+".join(f"{c:.2f}" for c in r.load_cpu) or "none"
    cells = [
        str(r.seed),
        str(r.load),
        r.result.replace("|", "/"),
        _f(r.wall_s),
        r.circuits,
        fs,
        "-" if m is None else str(m.turn_samples),
        authority,
        "-" if m is None else f"{m.highest_roll_s:.2f}",
        late,
        "-" if j is None else f"{j.longest_period_ms:.0f}",
        _f(r.watchdog_gap_s),
        f"{loads} / {_f(r.app_cpu, 2)} / {_f(r.sim_cpu, 2)}",
        "-" if r.host_busy is None else f"{r.host_busy * 100:.0f} %",
        _episodes(r.walls),
    ]
    return "| " + " | ".join(cells) + " |"


def wall_notes(r: RunResult) -> list[str]:
    """One line per ``wall_too_close``: the reading it fired on against the truth before it."""
    if r.walls is None:
        return []
    return [
        f"wall_too_close on {e.detail}: in the {e.window_s:g} s before it the closest true"
        f" distance was {_f(e.true_closest_m, 2)} m, the closest Ping1D reading"
        f" {_f(e.ping1d_closest_m, 2)} m"
        for e in r.walls.episodes
    ]


def outcome(state: str, answer: dict[str, Any]) -> str:
    """The result column: ``completed``, the latching failsafe, or the end state and why."""
    mission = answer.get("mission") or {}
    life = answer.get("lifecycle") or {}
    if state == "finished" and not mission.get("aborted"):
        return "completed"
    if state == "failsafe":
        last = answer.get("last_failsafe") or {}
        return f"failsafe {last.get('fault')}:{last.get('source')} ({last.get('detail', '')})"
    return f"{state}: {mission.get('reason') or life.get('reason') or '?'}"


def exit_status(results: Sequence[RunResult]) -> int:
    """1 if any run raised a failsafe, else 3 if any did not complete, else 0."""
    if any(r.raised for r in results):
        return 1
    return 0 if all(r.completed for r in results) else 3
