"""rovapp tune: a tiny Optuna study, resumed, its best values an overlay of the base config."""

from __future__ import annotations

import sqlite3
import tomllib

import pytest

from rovapp.cli import main
from rovapp.config_layers import ConfigSpec, load_layered
from rovapp.sweep.runner import CellResult
from rovapp.sweep.tune import TuneSection, run_value
from tests.sweep.conftest import ROOT, SpecWriter

TUNE = """
[axes]
direction = ["1-2-3-4"]

[tune]
trials = {trials}
seeds = [11]
require = "no_collision"
startup_trials = 1

[tune.objective]
heading_rmse_deg = 1.0

[tune.params."behaviours.heading.controller.gu"]
low = 0.05
high = 0.2
"""


def test_a_tiny_study_resumes_and_writes_a_usable_overlay(
    write_spec: SpecWriter, capsys: pytest.CaptureFixture[str]
) -> None:
    spec = write_spec(TUNE.format(trials=2), max_sim_s=30)
    assert main(["tune", str(spec), "--jobs", "1", "--no-progress"]) == 0
    captured = capsys.readouterr()
    assert captured.out.startswith("best objective ")
    assert "2 trials in the study (2 run now)" in captured.err
    out = spec.parent / "out"
    with sqlite3.connect(out / "study.db") as db:
        assert db.execute("select count(*) from trials").fetchone() == (2,)
    # resumed: one more trial, not three
    spec.write_text(spec.read_text().replace("trials = 2", "trials = 3"))
    assert main(["tune", str(spec), "--jobs", "1", "--no-progress"]) == 0
    assert "3 trials in the study (1 run now)" in capsys.readouterr().err
    assert len(list((out / "runs").glob("*.json"))) == 3
    best = tomllib.loads((out / "best.toml").read_text())
    gu = best["behaviours"]["heading"]["controller"]["gu"]
    assert 0.05 <= gu <= 0.2
    # the overlay works on the base config as --config base --config best.toml
    loaded = load_layered(ConfigSpec((ROOT / "config.toml", out / "best.toml"))).loaded
    controller = next(b for b in loaded.behaviours if b.name == "heading").config.controller  # type: ignore[attr-defined]
    assert controller.gu == gu
    assert load_layered(ConfigSpec((out / "best-config.toml",))).loaded.root.app


def test_run_value_weights_metrics_and_penalises_failures() -> None:
    tune = TuneSection.model_validate(
        {
            "trials": 1,
            "seeds": [1],
            "objective": {"heading_rmse_deg": 2.0, "collisions": 10.0},
            "params": {"a.b": {"low": 0, "high": 1}},
            "require": "no_collision",
            "failure_penalty": 99.0,
        }
    )
    summary = {
        "circuits_completed": 0,
        "circuits_planned": 4,
        "collisions": 0,
        "corners": {"detected": 0, "missed": 0, "false": 0},
        "heading_rmse_deg": 1.5,
    }
    ok = CellResult("c", {}, "ok", summary)
    assert run_value(ok, tune) == pytest.approx(3.0)
    assert run_value(CellResult("c", {}, "failed", error="x"), tune) == 99.0
    assert run_value(CellResult("c", {}, "ok", summary | {"collisions": 1}), tune) == 99.0
    assert run_value(CellResult("c", {}, "ok", summary | {"heading_rmse_deg": None}), tune) == 99.0
    strict = tune.model_copy(update={"require": "success"})
    assert run_value(ok, strict) == 99.0  # 0 of 4 circuits


@pytest.mark.parametrize(
    ("tune", "fragment"),
    [
        ("", "tune: the [tune] table is missing"),
        (TUNE.format(trials=0), "tune.trials = 0"),
        (
            TUNE.format(trials=1).replace("heading_rmse_deg = 1.0", "speed = 1.0"),
            "unknown metric 'speed'",
        ),
        (TUNE.format(trials=1).replace("high = 0.2", "high = 0.01"), "low < high"),
        (
            TUNE.format(trials=1).replace("high = 0.2", "high = 50.0"),
            "behaviours.heading.controller.gu=50.0",
        ),
    ],
)
def test_bad_tune_spec_is_one_message_and_exit_2(
    write_spec: SpecWriter, capsys: pytest.CaptureFixture[str], tune: str, fragment: str
) -> None:
    spec = write_spec(tune)
    assert main(["tune", str(spec), "--jobs", "1"]) == 2
    err = capsys.readouterr().err
    assert err.count("rovapp: error:") == 1 and str(spec) in err and fragment in err
    assert "Traceback" not in err


@pytest.mark.parametrize("kind", ["it2", "t1", "pid"])
def test_the_shipped_fair_comparison_specs_are_valid(kind: str) -> None:
    """bench/fair: the three studies have one budget, and their search spaces are valid."""
    from rovapp.sweep.cells import expand, load_base
    from rovapp.sweep.spec import load_spec
    from rovapp.sweep.tune import _check_bounds, _load

    path = ROOT / "bench" / "fair" / f"tune-{kind}.toml"
    spec, tune = _load(path, ())
    assert spec.axes.controller == [kind]
    budget = (tune.trials, tune.seed_list(), spec.axes.direction, spec.axes.noise, tune.objective)
    _, reference = _load(ROOT / "bench" / "fair" / "tune-it2.toml", ())
    assert budget[0:2] == (reference.trials, reference.seed_list())
    assert budget[4] == reference.objective and tune.sampler_seed == reference.sampler_seed
    cells = expand(spec, load_base(path, spec))
    _check_bounds(path, cells, tune)  # every corner of the search space is a valid config
    evaluation = load_spec(ROOT / "bench" / "fair" / "eval.toml")
    assert len(evaluation.axes.seeds()) >= 20
    assert not set(evaluation.axes.seeds()) & set(tune.seed_list())  # fresh seeds
    assert f"out/tune-{kind}/best.toml" in [c for a in evaluation.arms for c in a.config]
