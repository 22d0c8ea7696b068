"""The issue's acceptance runs: the paper's mission from ten random starts, both directions.

Each case is one full lockstep mission (2 circuits at the first depth, 2 at 2.0 m) through the
real drivers, MAVLink link and output stage, with the shipped FIT2-FELM contour model and the
default sensor noise. Targets: every planned circuit, no collision, wall-distance RMSE < 0.08 m
and depth RMSE < 0.05 m after settling, corner recall >= 0.95.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from rovapp.cli import main
from tests.demo.background_missions import BACKGROUND


@pytest.mark.slow
@pytest.mark.background_missions
@pytest.mark.timeout(1800)
@pytest.mark.parametrize("direction", ["1-2-3-4", "4-3-2-1"])
def test_missions_from_ten_random_starts(shipped_config: dict[str, Any], direction: str) -> None:
    # Per run: every circuit, no collision, the RMSE targets, neutral and disarmed at the end.
    # Corner recall is judged over the ten runs together (16 corners a run, 160 in all). The
    # runs started when the test was collected (tests/demo/background_missions.py): this test
    # runs last and waits for them.
    detected = missed = 0
    failures = []
    results = BACKGROUND.results(shipped_config, direction)
    for seed, s, safe in results:
        detected += s["corners"]["detected"]
        missed += s["corners"]["missed"]
        ok = (
            s["exit_status"] == 0
            and s["circuits_completed"] == s["circuits_planned"] == 4
            and s["collisions"] == 0
            and s["wall_distance_rmse_m"] is not None
            and s["wall_distance_rmse_m"] < 0.08
            and s["depth_rmse_m"] is not None
            and s["depth_rmse_m"] < 0.05
            and safe
        )
        if not ok:
            failures.append((seed, s))
    assert not failures, failures
    recall = detected / (detected + missed)
    assert recall >= 0.95, (detected, missed)


def test_demo_cli_json_summary_and_figures(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(Path(__file__).resolve().parents[2])
    out = tmp_path / "figs"
    assert main(["demo", "--seed", "3", "--json", "--out", str(out)]) == 0
    summary = json.loads(capsys.readouterr().out)
    for key in (
        "circuits_completed",
        "circuits_planned",
        "collisions",
        "corners",
        "wall_distance_rmse_m",
        "depth_rmse_m",
        "heading_rmse_deg",
        "onboard_accuracy",
        "confusion_matrix",
        "sim_time_s",
        "wall_time_s",
    ):
        assert key in summary
    assert set(summary["corners"]) == {"detected", "missed", "false"}
    assert sum(map(sum, summary["confusion_matrix"])) == summary["classifications"] > 0
    assert summary["onboard_accuracy"] > 0.8
    assert set(summary["behaviours"]) == {"heading", "depth", "edge", "cruise", "contour"}
    assert len(summary["rules"]) == 8
    names = ("trajectory.png", "depth.png", "sonar.png", "confusion.png", "activations.png")
    for name in (*names, "summary.json"):
        assert (out / name).stat().st_size > 1000 or name == "summary.json"
