"""The demo's summary: circuits, collisions, corners, RMSEs after settling, on-board accuracy.

Definitions (so that the figures mean the same in every report):

* **wall-distance RMSE**: truth distance from the sonar to the followed wall minus the mission's
  d_w for that wall, over samples in FOLLOW at least ``settle_s`` after FOLLOW was entered and
  with the truth's followed wall equal to the mission's wall.
* **depth RMSE**: truth depth minus d_ref over samples in FOLLOW at least ``settle_s`` after the
  last change of d_ref.
* **heading RMSE**: truth heading minus the followed wall's parallel heading (clockwise circuit:
  90°·k for wall k; anticlockwise: 90°·k − 180°), over the same samples as the wall distance.
* **corners**: every start of a TURN is a corner decision. It is *false* when the truth label
  at that moment was wall (whoever triggered it: the classification, or the front-distance
  safety net reacting to a spurious return); at a true corner it is *detected* when the contour
  classification triggered it and *missed* when the safety net had to force it.
  Recall = detected / (detected + missed).
* **on-board accuracy**: every smoothed classification the contour behaviour published while
  the vehicle was following or reacquiring a wall, against the truth label of that moment.
* **behaviours** and **rules**: each behaviour's share of active time and mean activation,
  each arbiter rule's share of the time it was the strongest and its mean firing strength
  (:mod:`rovapp.demo.behaviour_stats`, over every control cycle of the run).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

from rovapp.demo.trace import Trace, TraceSample

__all__ = ["summarise", "wall_heading_deg"]

_FOLLOW = "follow"
_TURN = "turn"


def wall_heading_deg(wall: int, clockwise: bool) -> float:
    """Heading parallel to ``wall`` when following it (tank frame, degrees)."""
    return (90.0 * wall - (0.0 if clockwise else 180.0)) % 360.0


def _rmse(errors: Sequence[float]) -> float | None:
    good = [e for e in errors if math.isfinite(e)]
    return math.sqrt(sum(e * e for e in good) / len(good)) if good else None


def _wrap(deg: float) -> float:
    return (deg + 180.0) % 360.0 - 180.0


def _settled(samples: Sequence[TraceSample], settle_s: float) -> tuple[list[float], ...]:
    wall_err: list[float] = []
    head_err: list[float] = []
    depth_err: list[float] = []
    follow_since = math.inf
    ref_since = 0.0
    last_ref = math.nan
    clockwise = True
    for s in samples:
        if s.depth_ref_m != last_ref:
            last_ref, ref_since = s.depth_ref_m, s.t
        if s.phase != _FOLLOW:
            follow_since = math.inf
            continue
        follow_since = min(follow_since, s.t)
        if s.t - follow_since < settle_s:
            continue
        if s.t - ref_since >= settle_s:
            depth_err.append(s.z - s.depth_ref_m)
        if s.followed_wall == s.wall and s.wall > 0:
            wall_err.append(s.wall_distance_m - s.target_wall_distance_m)
            # Direction of travel tells the circuit sense: use the nearer of the two headings.
            cw = _wrap(s.yaw_deg - wall_heading_deg(s.wall, True))
            acw = _wrap(s.yaw_deg - wall_heading_deg(s.wall, False))
            clockwise = abs(cw) <= abs(acw)
            head_err.append(cw if clockwise else acw)
    return wall_err, head_err, depth_err


def _corners(samples: Sequence[TraceSample]) -> dict[str, int]:
    detected = missed = false = 0
    prev: TraceSample | None = None
    for s in samples:
        if prev is not None and s.phase == _TURN and prev.phase != _TURN:
            at_corner = s.truth_label == 1 or prev.truth_label == 1
            if not at_corner:
                false += 1  # a turn with no corner there, by the classifier or the safety net
            elif s.corners_forced > prev.corners_forced:
                missed += 1
            else:
                detected += 1
        prev = s
    return {"detected": detected, "missed": missed, "false": false}


def summarise(
    trace: Trace,
    *,
    circuits_planned: int,
    collisions: int,
    sim_time_s: float,
    wall_time_s: float,
    settle_s: float = 5.0,
) -> dict[str, Any]:
    """The ``rovapp demo --json`` summary of one run."""
    samples = trace.samples
    wall_err, head_err, depth_err = _settled(samples, settle_s)
    scored = [c for c in trace.classifications if c.phase in {"follow", "reacquire", "turn"}]
    matrix = [[0, 0], [0, 0]]
    for c in scored:
        matrix[c.truth][c.predicted] += 1
    correct = matrix[0][0] + matrix[1][1]
    corners = _corners(samples)
    found = corners["detected"] + corners["missed"]
    rmse_wall, rmse_depth, rmse_head = _rmse(wall_err), _rmse(depth_err), _rmse(head_err)
    return {
        "circuits_completed": samples[-1].circuits_completed if samples else 0,
        "circuits_planned": circuits_planned,
        "collisions": collisions,
        "corners": corners,
        "corner_recall": corners["detected"] / found if found else None,
        "wall_distance_rmse_m": None if rmse_wall is None else round(rmse_wall, 4),
        "depth_rmse_m": None if rmse_depth is None else round(rmse_depth, 4),
        "heading_rmse_deg": None if rmse_head is None else round(rmse_head, 3),
        "onboard_accuracy": round(correct / len(scored), 4) if scored else None,
        "confusion_matrix": matrix,
        "classifications": len(scored),
        "sim_time_s": round(sim_time_s, 2),
        "wall_time_s": round(wall_time_s, 2),
        **trace.behaviours.summary(),
    }
