"""The issue's acceptance runs: the paper's mission from ten random starts, both directions.

Each case is one full lockstep mission (2 circuits at the first depth, 2 at 2.0 m) through the
real drivers, MAVLink link and output stage, with the shipped FIT2-FELM contour model and the
default sensor noise. Targets: every planned circuit, no collision, wall-distance RMSE < 0.08 m
and depth RMSE < 0.05 m after settling, corner recall >= 0.95.
"""

from __future__ import annotations

import json
import multiprocessing
import os
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import pytest

from rovapp.cli import main
from rovapp.config import parse_config
from rovapp.demo import variants
from rovapp.demo.lockstep import run_in_lockstep_loop, run_lockstep

SEEDS = range(10)


def _loaded(data: dict[str, Any], seed: int, direction: str) -> Any:
    overrides = variants.start_overrides(seed, data) | variants.direction_overrides(direction, data)
    return parse_config(variants.apply(data, overrides), "config.toml")


def _mission(data: dict[str, Any], seed: int, direction: str) -> tuple[int, dict[str, Any], bool]:
    """One full mission in a worker process: (seed, summary, neutral and disarmed at the end)."""
    result = run_in_lockstep_loop(
        run_lockstep(_loaded(data, seed, direction), max_sim_s=1800.0, step_s=1.0)
    )
    safe = not result.runner.autopilot.armed and set(result.runner.sim.motor_pwm) == {1500.0}
    summary = {k: v for k, v in result.summary.items() if k != "start_pose"}
    return seed, {**summary, "exit_status": result.exit_status}, safe


@pytest.mark.slow
@pytest.mark.timeout(1200)
@pytest.mark.parametrize("direction", ["1-2-3-4", "4-3-2-1"])
def test_missions_from_ten_random_starts(shipped_config: dict[str, Any], direction: str) -> None:
    # Per run: every circuit, no collision, the RMSE targets, neutral and disarmed at the end.
    # Corner recall is judged over the ten runs together (16 corners a run, 160 in all). The
    # runs are independent and deterministic for their seed: one worker process per core
    # (spawned: a fresh interpreter, no event loop or thread of pytest's inherited).
    detected = missed = 0
    failures = []
    workers = max(1, min(len(SEEDS), os.cpu_count() or 1))
    spawn = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(workers, mp_context=spawn) as pool:
        runs = [pool.submit(_mission, shipped_config, seed, direction) for seed in SEEDS]
        results = [run.result() for run in runs]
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
