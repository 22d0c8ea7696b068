"""Sweep runs: table and run files, resume after a crash, failed cells, CSV, the report."""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import Any

import pytest

from rovapp.cli import main
from rovapp.sweep import store
from rovapp.sweep.executors import SerialExecutor
from rovapp.sweep.metrics import METRICS, NOT_DETERMINISTIC
from rovapp.sweep.runner import CellTask, run_cell
from rovapp.sweep.stats import mean_ci, wilson
from rovapp.sweep.sweeper import run_sweep
from tests.sweep.conftest import SpecWriter, comparable


def test_a_sweep_writes_one_row_and_one_run_file_per_cell(serial_sweep: Path) -> None:
    out = serial_sweep.parent / "out"
    rows = store.read_table(out)
    assert store.table_path(out).name == "results.parquet"
    assert [r["seed"] for r in rows] == [1, 2, 3]
    assert all(r["status"] == "ok" and r["error"] is None for r in rows)
    assert set(METRICS) <= set(rows[0])
    assert {"controller", "noise", "direction", "obstacle", "seed"} <= set(rows[0])
    for row in rows:
        record = json.loads((out / "runs" / f"{row['cell_id']}.json").read_text())
        assert record["summary"]["sim_seed"] == row["seed"]
        assert record["summary"]["start_pose"]["x_m"] == row["start_x_m"]
        assert record["trace_sha256"] == row["trace_sha256"]
    # different seeds, different runs
    assert len({r["trace_sha256"] for r in rows}) == 3
    assert (out / "spec.toml").read_text() == serial_sweep.read_text()


def test_a_rerun_skips_done_cells_and_resumes_after_a_crash(
    serial_sweep: Path, tmp_path: Path
) -> None:
    spec = tmp_path / "spec.toml"
    shutil.copy(serial_sweep, spec)
    shutil.copytree(serial_sweep.parent / "out", tmp_path / "out")
    before = store.read_table(tmp_path / "out")
    outcome = run_sweep(spec, SerialExecutor(), progress=False)
    assert (outcome.ok, outcome.skipped) == (0, 3)
    # a crash: one run lost, one half-written file left behind
    lost = tmp_path / "out" / "runs" / f"{before[1]['cell_id']}.json"
    lost.rename(lost.with_suffix(".json.tmp"))
    outcome = run_sweep(spec, SerialExecutor(), progress=False)
    assert (outcome.ok, outcome.skipped) == (1, 2)
    assert comparable(store.read_table(tmp_path / "out")) == comparable(before)


def test_a_failed_cell_records_its_error_and_the_others_run(tmp_path: Path) -> None:
    good = json.loads(json.dumps(_shipped()))
    bad = json.loads(json.dumps(good)) | {"sim": {"tank": {"length_x_m": -1}}}
    tasks = [
        CellTask("bad", {"seed": 1}, bad, 2.0),
        CellTask("old", {"seed": 1}, good, 2.0, version="0.0.0-other"),
        CellTask("good", {"seed": 1}, good, 2.0),
    ]
    results = list(SerialExecutor().run(tasks))
    assert [r.status for r in results] == ["failed", "failed", "ok"]
    assert results[0].error is not None and "sim.tank.length_x_m = -1" in results[0].error
    assert results[1].error is not None and "0.0.0-other" in results[1].error
    for r in results:
        store.write_result(tmp_path, r)
    assert store.done_ids(tmp_path) == {"good"}  # failed cells are tried again on a rerun
    store.write_table(tmp_path, ["bad", "good"])
    rows = store.read_table(tmp_path)
    assert rows[0]["status"] == "failed" and rows[0]["circuits_completed"] is None
    assert "length_x_m" in rows[0]["error"]
    assert rows[1]["status"] == "ok" and rows[1]["sim_time_s"] is not None


def _shipped() -> dict[str, Any]:
    import tomllib

    from tests.sweep.conftest import ROOT

    return tomllib.loads((ROOT / "config.toml").read_text(encoding="utf-8"))


def test_the_csv_table_reads_back_as_the_parquet_one(serial_sweep: Path, tmp_path: Path) -> None:
    shutil.copytree(serial_sweep.parent / "out", tmp_path / "out")
    out = tmp_path / "out"
    parquet = store.read_table(out)
    path = store.write_table(out, [r["cell_id"] for r in parquet], fmt="csv")
    assert path.name == "results.csv" and not (out / "results.parquet").exists()
    assert store.read_table(out) == parquet


def test_the_cell_runner_is_deterministic(serial_sweep: Path) -> None:
    rows = store.read_table(serial_sweep.parent / "out")
    record = json.loads(
        (serial_sweep.parent / "out" / "runs" / f"{rows[0]['cell_id']}.json").read_text()
    )
    from rovapp.sweep.sweeper import plan, tasks_of

    spec, cells, _ = plan(serial_sweep)
    again = run_cell(tasks_of(spec, cells[:1], "x")[0])
    assert again.trace_sha256 == record["trace_sha256"]
    assert {k: v for k, v in again.summary.items() if k not in NOT_DETERMINISTIC} == {
        k: v for k, v in record["summary"].items() if k not in NOT_DETERMINISTIC
    }


def test_t_intervals_and_wilson_intervals() -> None:
    m = mean_ci([1.0, 2.0, None, 3.0])
    assert m.n == 3 and m.mean == 2.0
    assert m.low == pytest.approx(2 - 4.302653 / 3**0.5, abs=1e-5)
    assert m.high == pytest.approx(2 + 4.302653 / 3**0.5, abs=1e-5)
    assert mean_ci([5.0]).low is None and mean_ci([None]).mean is None
    r = wilson(5, 10)
    assert (r.low, r.high) == (pytest.approx(0.2366, abs=1e-4), pytest.approx(0.7634, abs=1e-4))
    zero = wilson(0, 10)
    assert zero.low == 0.0 and zero.high == pytest.approx(0.2775, abs=1e-4)


def test_the_report_has_cells_intervals_and_plots(
    serial_sweep: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "out"
    shutil.copytree(serial_sweep.parent / "out", out)
    # a second controller's rows: the same runs labelled pid, so the report has two cells
    rows = store.read_table(out)
    for row in rows:
        record = json.loads((out / "runs" / f"{row['cell_id']}.json").read_text())
        record["cell_id"] += "p"
        record["params"]["controller"] = "pid"
        record["summary"]["collisions"] = 1
        (out / "runs" / f"{record['cell_id']}.json").write_text(json.dumps(record))
    store.write_table(out, [r["cell_id"] for r in rows] + [r["cell_id"] + "p" for r in rows])
    assert main(["sweep", "report", str(out)]) == 0
    text = capsys.readouterr().out
    assert text == (out / "report.md").read_text()
    assert "| controller | runs | failed | success |" in text
    assert "Student-t" in text and "Wilson" in text
    cells = (out / "cells.csv").read_text().splitlines()
    assert len(cells) == 3 and cells[0].startswith("controller,noise,direction,obstacle,runs,")
    pid = next(line for line in cells if line.startswith("pid"))
    assert ",3,0,0.0,0.0," in pid  # 3 runs, 0 failed, success 0 [0, ...]
    plots = sorted(p.name for p in (out / "plots").iterdir())
    assert "collisions__controller.png" in plots and "success__controller.png" in plots
    assert not any(p.endswith("__seed.png") for p in plots)
    assert (out / "plots" / "collisions__controller.png").read_bytes()[:4] == b"\x89PNG"


def test_report_of_a_directory_without_a_table(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["sweep", "report", str(tmp_path)]) == 2
    assert "no results.parquet or results.csv" in capsys.readouterr().err


def test_sweep_command_end_to_end(
    write_spec: SpecWriter, capsys: pytest.CaptureFixture[str]
) -> None:
    spec = write_spec("[axes]\nseed = [3]\n", max_sim_s=3)
    assert main(["sweep", str(spec), "--jobs", "1", "--no-progress"]) == 0
    err = capsys.readouterr().err
    assert "1 cells: 1 run now, 0 done before, 0 failed" in err
    assert main(["sweep", str(spec), "--jobs", "1", "--no-progress"]) == 0
    assert "1 cells: 0 run now, 1 done before" in capsys.readouterr().err


def test_the_process_pool_gives_the_serial_results(serial_sweep: Path, tmp_path: Path) -> None:
    from rovapp.sweep.executors import PoolExecutor

    pool = PoolExecutor(2)
    try:
        outcome = run_sweep(serial_sweep, pool, out=tmp_path / "pool", progress=False)
    finally:
        pool.close()
    assert (outcome.ok, outcome.failed) == (3, 0)
    local = store.read_table(serial_sweep.parent / "out")
    assert comparable(store.read_table(tmp_path / "pool")) == comparable(local)
