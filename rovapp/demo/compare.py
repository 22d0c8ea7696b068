"""``rovapp demo --compare``: one table row per (controller, noise level) over several seeds."""

from __future__ import annotations

import statistics
from collections.abc import Sequence
from typing import Any

__all__ = ["aggregate", "format_table"]


def _mean(values: Sequence[float | None]) -> float | None:
    good = [v for v in values if v is not None]
    return statistics.fmean(good) if good else None


def aggregate(kind: str, noise: str, runs: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Summarise the runs of one cell: completion, collisions, RMSEs, corner recall."""
    done = sum(r["circuits_completed"] >= r["circuits_planned"] for r in runs)
    detected = sum(r["corners"]["detected"] for r in runs)
    missed = sum(r["corners"]["missed"] for r in runs)
    return {
        "controller": kind,
        "noise": noise,
        "runs": len(runs),
        "completed_runs": done,
        "circuits": f"{sum(r['circuits_completed'] for r in runs)}/"
        f"{sum(r['circuits_planned'] for r in runs)}",
        "collisions": sum(r["collisions"] for r in runs),
        "wall_distance_rmse_m": _mean([r["wall_distance_rmse_m"] for r in runs]),
        "depth_rmse_m": _mean([r["depth_rmse_m"] for r in runs]),
        "heading_rmse_deg": _mean([r["heading_rmse_deg"] for r in runs]),
        "corner_recall": detected / (detected + missed) if detected + missed else None,
        "false_corners": sum(r["corners"]["false"] for r in runs),
        "onboard_accuracy": _mean([r["onboard_accuracy"] for r in runs]),
    }


def format_table(rows: Sequence[dict[str, Any]]) -> str:
    """A plain-text table of :func:`aggregate` rows."""

    def f(v: Any, digits: int = 3) -> str:
        return "n/a" if v is None else (f"{v:.{digits}f}" if isinstance(v, float) else str(v))

    head = (
        f"{'controller':10} {'noise':7} {'complete':>8} {'circuits':>8} {'collisions':>10} "
        f"{'wall RMSE m':>11} {'depth RMSE m':>12} {'head RMSE °':>11} {'recall':>6} "
        f"{'false':>5} {'accuracy':>8}"
    )
    lines = [head, "-" * len(head)]
    for r in rows:
        lines.append(
            f"{r['controller']:10} {r['noise']:7} {r['completed_runs']:>4}/{r['runs']:<3} "
            f"{r['circuits']:>8} {r['collisions']:>10} {f(r['wall_distance_rmse_m']):>11} "
            f"{f(r['depth_rmse_m']):>12} {f(r['heading_rmse_deg'], 2):>11} "
            f"{f(r['corner_recall'], 2):>6} {r['false_corners']:>5} {f(r['onboard_accuracy']):>8}"
        )
    return "\n".join(lines)
