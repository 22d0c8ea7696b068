"""The demo's summary as flat table columns: one scalar per key, nested tables spelled out."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

__all__ = ["METRICS", "NOT_DETERMINISTIC", "flatten", "success"]

#: Every column a run's summary gives (``rovapp demo --json``, flattened). The confusion matrix
#: is spelled ``confusion_<true>_<predicted>``, 0 wall and 1 corner; ``success`` is the demo's
#: exit status 0 (every planned circuit completed, no collision).
METRICS: tuple[str, ...] = (
    "success",
    "circuits_completed",
    "circuits_planned",
    "collisions",
    "corners_detected",
    "corners_missed",
    "corners_false",
    "corner_recall",
    "wall_distance_rmse_m",
    "depth_rmse_m",
    "heading_rmse_deg",
    "onboard_accuracy",
    "classifications",
    "confusion_0_0",
    "confusion_0_1",
    "confusion_1_0",
    "confusion_1_1",
    "sim_time_s",
    "wall_time_s",
    "real_time_factor",
    "exit_reason",
    "start_x_m",
    "start_y_m",
    "start_depth_m",
    "start_yaw_deg",
)

#: Columns measured on the wall clock: they differ between two runs of the same cell.
NOT_DETERMINISTIC = frozenset({"wall_time_s", "real_time_factor"})


def success(summary: Mapping[str, Any]) -> bool:
    """What ``rovapp demo`` exits 0 for: every planned circuit, no collision."""
    return bool(
        summary["circuits_completed"] >= summary["circuits_planned"] and summary["collisions"] == 0
    )


def flatten(summary: Mapping[str, Any]) -> dict[str, Any]:
    """The :data:`METRICS` columns of one summary (keys it lacks are None)."""
    out: dict[str, Any] = {"success": success(summary)}
    for key, value in summary.items():
        if key == "corners":
            out |= {f"corners_{k}": v for k, v in value.items()}
        elif key == "confusion_matrix":
            out |= {
                f"confusion_{i}_{j}": n for i, row in enumerate(value) for j, n in enumerate(row)
            }
        elif key == "start_pose":
            out |= {f"start_{k}": value[k] for k in ("x_m", "y_m", "depth_m", "yaw_deg")}
        elif key not in ("direction", "sim_seed"):  # the cell's parameters say these
            out[key] = value
    return {m: out.get(m) for m in METRICS}
