"""What a service run left behind, read back: its journal (JSON log lines) and its recording.

Used by the wall-clock false-alarm sweep (:mod:`rovapp.demo.loaded_false_alarms`):

* :func:`journal_failsafes` — every failsafe that became active, from the ``failsafe`` lines;
* :func:`replay_thrusters` — the dead-thruster detector's margins (turn samples, lowest median
  yaw authority, longest roll count). The supervisor keeps them (``ThrusterWatch``) but
  publishes them nowhere, neither in ``rovapp status`` nor in the journal, so they are
  recomputed: the recorded ``vehicle.telemetry`` (ATTITUDE and SERVO_OUTPUT_RAW, with the
  app's own arrival stamps) is fed, in recorded order, to a fresh ``ThrusterWatch`` from the
  run's START on — exactly what ``SafetySupervisor._drain`` feeds it (keep the two in step);
* :func:`arrival_jitter` — how late the autopilot's ATTITUDE reached the app: its arrival
  stamp against the autopilot's own ``time_boot_ms``, beyond the smallest such delay (what
  the detector's stamps carry), and the longest ATTITUDE period on the autopilot's clock (a
  simulator frame that ran late on a busy host shows there: the autopilot ticks on frames);
* :func:`wall_truth` — how close the vehicle really came to the wall it followed: the
  simulator's ground truth (``sim.truth``, which ``rovapp sim`` sends as DEBUG_VECT) against
  each ``wall_too_close`` the supervisor raised, and the Ping1D's reading at that moment, so
  that a true approach can be told from a false reading.
"""

from __future__ import annotations

import itertools
import json
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rovapp.messages import (
    FailsafeEvent,
    LifecycleStatus,
    MavlinkTelemetry,
    RangeReading,
    SimTruth,
    ThrusterCheck,
)
from rovapp.ops.replay import RecordedMessage, read_recording
from rovapp.safety.config import ThrusterWatchConfig
from rovapp.safety.thrusters import ThrusterWatch

__all__ = [
    "ArrivalJitter",
    "JournalFailsafe",
    "ThrusterMargins",
    "WallEpisode",
    "WallTruth",
    "arrival_jitter",
    "journal_events",
    "journal_failsafes",
    "read_segments",
    "replay_thrusters",
    "run_started_at",
    "wall_truth",
]


@dataclass(frozen=True)
class JournalFailsafe:
    """One failsafe activation as the journal has it."""

    fault: str
    source: str
    reaction: str
    detail: str

    def __str__(self) -> str:
        return f"{self.fault}:{self.source} ({self.detail})" if self.detail else self.fault


@dataclass(frozen=True)
class ThrusterMargins:
    """The replayed dead-thruster detector: its margins and what it reported, if it fired.

    ``check`` is what the supervisor publishes as ``SafetyStatus.thrusters``.
    """

    check: ThrusterCheck
    detected: tuple[str, str] | None


@dataclass(frozen=True)
class ArrivalJitter:
    """ATTITUDE's timing as the app received it.

    The arrival delay beyond the smallest one (ms), the longest gap between two arrivals (s),
    and the longest ATTITUDE period on the autopilot's own clock (ms, its ``time_boot_ms``; the
    emulator streams at 10 Hz: 100 ms while the simulator keeps real time, more when its frames
    ran late).
    """

    samples: int
    p50_ms: float
    p99_ms: float
    max_ms: float
    longest_gap_s: float
    longest_period_ms: float


def journal_events(lines: Iterable[str]) -> list[dict[str, Any]]:
    """The JSON log lines of ``lines`` (anything else, e.g. a traceback, is skipped)."""
    out = []
    for line in lines:
        if not line.startswith("{"):
            continue
        try:
            event = json.loads(line)
        except json.JSONDecodeError:
            continue
        if isinstance(event, dict):
            out.append(event)
    return out


def journal_failsafes(events: Iterable[dict[str, Any]]) -> list[JournalFailsafe]:
    """Every failsafe that became active (``failsafe`` lines with ``active`` true), in order."""
    return [
        JournalFailsafe(
            str(e.get("fault", "?")),
            str(e.get("source", "")),
            str(e.get("reaction", "")),
            str(e.get("detail", "")),
        )
        for e in events
        if e.get("event") == "failsafe" and e.get("active") is True
    ]


def read_segments(directory: Path) -> list[RecordedMessage]:
    """Every message of the finished segments (``*.mcap``) in ``directory``, in order."""
    return list(read_recording(sorted(directory.glob("*.mcap"))))


def run_started_at(messages: Iterable[RecordedMessage]) -> float | None:
    """When the first run started: the ``since`` of the first recorded ``running`` state."""
    for m in messages:
        if isinstance(m.message, LifecycleStatus) and m.message.state == "running":
            return m.message.since
    return None


def _telemetry(
    messages: Iterable[RecordedMessage], since: float, name: str
) -> Iterable[MavlinkTelemetry]:
    for m in messages:
        msg = m.message
        if isinstance(msg, MavlinkTelemetry) and msg.name == name and msg.stamp >= since:
            yield msg


def replay_thrusters(
    messages: Sequence[RecordedMessage], config: ThrusterWatchConfig, since: float
) -> ThrusterMargins:
    """Feed the telemetry from ``since`` (the START) to a fresh ``ThrusterWatch``; its margins."""
    watch = ThrusterWatch(config)
    for m in messages:
        msg = m.message
        if not isinstance(msg, MavlinkTelemetry) or msg.stamp < since:
            continue
        if msg.name == "ATTITUDE":
            watch.offer_attitude(msg.fields, msg.stamp)
        elif msg.name == "SERVO_OUTPUT_RAW":
            watch.offer_servo(msg.fields, msg.stamp)
    return ThrusterMargins(watch.check(), watch.fault())


def _quantile(ordered: Sequence[float], q: float) -> float:
    return ordered[min(len(ordered) - 1, max(0, math.ceil(q * len(ordered)) - 1))]


def arrival_jitter(messages: Sequence[RecordedMessage], since: float) -> ArrivalJitter | None:
    """ATTITUDE's arrival delay spread from ``since`` on; ``None`` without two of them."""
    stamps: list[float] = []
    boots: list[float] = []
    delays: list[float] = []
    for msg in _telemetry(messages, since, "ATTITUDE"):
        boot_ms = msg.fields.get("time_boot_ms")
        if boot_ms is None or not math.isfinite(boot_ms):
            continue
        stamps.append(msg.stamp)
        boots.append(boot_ms)
        delays.append(msg.stamp - boot_ms / 1000.0)
    if len(delays) < 2:
        return None
    floor = min(delays)
    late = sorted((d - floor) * 1000.0 for d in delays)
    gap = max(b - a for a, b in itertools.pairwise(stamps))
    period = max(b - a for a, b in itertools.pairwise(boots))
    return ArrivalJitter(
        len(late), _quantile(late, 0.5), _quantile(late, 0.99), late[-1], gap, period
    )


@dataclass(frozen=True)
class WallEpisode:
    """One ``wall_too_close`` activation against the ground truth before it.

    Over the ``window_s`` before the activation (the hold and a little more): the closest true
    distance from the sonar head to the wall its side beam sees (``SimTruth.wall_distance_m``,
    the quantity the side beams measure), and the closest Ping1D reading (``nan``: none).
    """

    stamp: float
    detail: str
    window_s: float
    true_closest_m: float
    ping1d_closest_m: float


@dataclass(frozen=True)
class WallTruth:
    """The ground truth recorded over a run (from the START on), against each wall check.

    ``samples`` truth messages; one :class:`WallEpisode` per ``wall_too_close`` activation. No
    run-wide "closest wall" is given: the truth's wall is the one the side beam sees, which
    at a corner (the vehicle nose-on to the next wall, slewed) is the wall ahead, close by
    design and the front net's business, not the wall check's.
    """

    samples: int
    episodes: tuple[WallEpisode, ...]


def _closest(values: Iterable[float]) -> float:
    finite = [v for v in values if math.isfinite(v)]
    return min(finite) if finite else math.nan


def wall_truth(
    messages: Sequence[RecordedMessage], since: float, window_s: float
) -> WallTruth | None:
    """The run's true wall distances and each ``wall_too_close`` against them.

    ``None`` when no ground truth was recorded (a run against a real autopilot, or a
    recording without ``sim.truth``). Stamps are the app's own (arrival) stamps throughout.
    """
    truths: list[SimTruth] = []
    pings: list[RangeReading] = []
    faults: list[FailsafeEvent] = []
    for m in messages:  # one pass: a recording holds ~50 messages a second
        msg = m.message
        if getattr(msg, "stamp", -math.inf) < since:
            continue
        if isinstance(msg, SimTruth):
            truths.append(msg)
        elif isinstance(msg, RangeReading):
            pings.append(msg)
        elif isinstance(msg, FailsafeEvent) and msg.active and msg.fault == "wall_too_close":
            faults.append(msg)
    if not truths:
        return None
    episodes = tuple(
        WallEpisode(
            f.stamp,
            f.detail,
            window_s,
            _closest(t.wall_distance_m for t in truths if f.stamp - window_s <= t.stamp <= f.stamp),
            _closest(p.distance_m for p in pings if f.stamp - window_s <= p.stamp <= f.stamp),
        )
        for f in faults
    )
    return WallTruth(len(truths), episodes)
