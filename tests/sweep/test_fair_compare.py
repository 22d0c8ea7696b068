"""bench/fair/compare.py: the paired reading of the fair comparison, on a table made by hand."""

from __future__ import annotations

import importlib.util
from pathlib import Path
from typing import Any

import pytest

ROOT = Path(__file__).resolve().parents[2]


def _module() -> Any:
    spec = importlib.util.spec_from_file_location("fair_compare", ROOT / "bench/fair/compare.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _rows() -> list[dict[str, Any]]:
    """Two arms, noise 1 and 6, seeds 1-3, both directions: wall RMSE made up to be checked.

    IT2: 0.010 at x1 and 0.020 at x6 (+0.010); PID: 0.012 at x1, 0.040 at x6 (+0.028), plus
    0.001 x seed so that the pairs matter. PID's run of seed 3, 4-3-2-1 at x6 failed.
    """
    rows = []
    for arm, base in (("it2-tuned", (0.010, 0.020)), ("pid-tuned", (0.012, 0.040))):
        for noise, value in zip((1.0, 6.0), base, strict=True):
            for seed in (1, 2, 3):
                for direction in ("1-2-3-4", "4-3-2-1"):
                    failed = (
                        arm == "pid-tuned" and noise == 6.0 and seed == 3 and direction[0] == "4"
                    )
                    rows.append(
                        {
                            "arm": arm,
                            "noise": noise,
                            "seed": seed,
                            "direction": direction,
                            "status": "error" if failed else "ok",
                            "success": not failed,
                            "wall_distance_rmse_m": None if failed else value + 0.001 * seed,
                            "collisions": 0,
                        }
                    )
    return rows


def test_paired_differences_and_degradation() -> None:
    fair = _module()
    rows = _rows()
    n, mean, low, high = fair.paired(rows, "it2-tuned", "pid-tuned", "wall_distance_rmse_m", 1.0)
    assert n == 6 and mean == pytest.approx(-0.002)
    assert low == pytest.approx(-0.002) and high == pytest.approx(-0.002)  # no spread
    n, mean, *_ = fair.paired(rows, "it2-tuned", "pid-tuned", "wall_distance_rmse_m", 6.0)
    assert n == 5 and mean == pytest.approx(-0.020)  # the failed run has no pair
    n, mean, *_ = fair.degradation(rows, "it2-tuned", "pid-tuned", "wall_distance_rmse_m", 1.0, 6.0)
    assert n == 5 and mean == pytest.approx(0.028 - 0.010)  # PID degrades more: IT2 more robust
    pooled = {(r["arm"], r["noise"]): r for r in fair.pooled(rows)}
    assert pooled[("pid-tuned", 6.0)]["runs"] == 6
    assert pooled[("pid-tuned", 6.0)]["success"].startswith("0.83 [")  # 5 of 6, Wilson interval
    assert pooled[("it2-tuned", 1.0)]["wall_distance_rmse_m"].startswith("0.012 [")


def test_the_report_has_the_three_tables_and_a_missing_reference_is_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    fair = _module()
    text = fair.report(_rows(), "it2-tuned")
    assert text.count("| arm | noise | runs | success |") == 1
    assert "| it2-tuned - pid-tuned | 6.0 |" in text
    assert "**Degradation from noise x1 to x6**" in text
    assert fair.main([str(tmp_path)]) == 2  # no table there
    assert "no results.parquet or results.csv" in capsys.readouterr().err
