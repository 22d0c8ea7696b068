"""`rovapp train` and `rovapp report table2` through their handlers."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import pytest

from rovapp.classifier import load_model, load_sonar_csv, write_sonar_csv
from rovapp.classifier.synthetic import synthetic_sonar
from rovapp.commands import report, train
from rovapp.errors import UsageError


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="rovapp")
    sub = parser.add_subparsers()
    train.register(sub)
    report.register(sub)
    return parser


def _run(argv: list[str]) -> int:
    args = _parser().parse_args(argv)
    return int(args.handler(args))


@pytest.fixture(scope="module")
def csv_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    X, y, depth = synthetic_sonar(120, seed=2)
    path = tmp_path_factory.mktemp("data") / "sonar.csv"
    write_sonar_csv(path, X, y, depth, metadata={"seed": 2})
    return path


@pytest.mark.parametrize("model", ["fit2felm", "elm", "it2felm-km"])
def test_train_writes_a_loadable_model(
    tmp_path: Path, csv_file: Path, model: str, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "m.json"
    assert (
        _run(
            ["train", "--data", str(csv_file), "--model", model, "--rules", "4", "--out", str(out)]
        )
        == 0
    )
    assert "training accuracy" in capsys.readouterr().out
    loaded = load_model(out, n_features=5)
    data = load_sonar_csv(csv_file)
    assert loaded.data_hash == data.source_hash
    assert loaded.feature_names == data.feature_names
    assert loaded.training["model"] == model
    assert loaded.training["n_samples"] == 120
    acc = float(np.mean(np.asarray(loaded.predict(data.X), dtype=int) == data.y))
    assert acc == pytest.approx(loaded.training["train_accuracy"])


def test_train_usage_errors(tmp_path: Path, csv_file: Path) -> None:
    with pytest.raises(UsageError, match="does not exist"):
        _run(
            [
                "train",
                "--data",
                str(csv_file),
                "--model",
                "elm",
                "--out",
                str(tmp_path / "x" / "m.json"),
            ]
        )
    with pytest.raises(UsageError, match="--rules"):
        _run(
            [
                "train",
                "--data",
                str(csv_file),
                "--model",
                "felm",
                "--rules",
                "0",
                "--out",
                str(tmp_path / "m.json"),
            ]
        )
    with pytest.raises(UsageError, match="cannot read"):
        _run(
            [
                "train",
                "--data",
                str(tmp_path / "none.csv"),
                "--model",
                "elm",
                "--out",
                str(tmp_path / "m.json"),
            ]
        )


def test_report_table2_json_and_plots(
    tmp_path: Path, csv_file: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert (
        _run(
            [
                "report",
                "table2",
                "--data",
                str(csv_file),
                "--folds",
                "2",
                "--rules",
                "3",
                "--json",
                "--plot",
                str(tmp_path),
            ]
        )
        == 0
    )
    rows = json.loads(capsys.readouterr().out)
    assert [r["model"] for r in rows] == ["egt2felm", "it2felm-km", "fit2felm", "felm", "elm"]
    for r in rows:
        assert set(r) == {
            "model",
            "train_acc",
            "train_time_s",
            "test_acc",
            "test_acc_std",
            "predict_us",
            "recipe",
        }
        assert r["recipe"] == "default"
        assert 0.5 < r["test_acc"] <= 1.0
    # SC and KM reach the same fixed point: same accuracy on the same folds.
    assert rows[1]["test_acc"] == rows[2]["test_acc"]
    names = sorted(p.name for p in tmp_path.iterdir())
    assert "table2_bars.png" in names and "confusion_fit2felm.png" in names
    assert (tmp_path / "table2_bars.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_report_table2_text(csv_file: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert _run(["report", "table2", "--data", str(csv_file), "--folds", "2", "--rules", "3"]) == 0
    text = capsys.readouterr().out
    assert "FIT2-FELM" in text and "EGT2-FELM" in text and "±" in text


@pytest.mark.parametrize("recipe", ["default", "paper"])
def test_report_table2_names_its_recipe(
    csv_file: Path, capsys: pytest.CaptureFixture[str], recipe: str
) -> None:
    argv = ["report", "table2", "--data", str(csv_file), "--folds", "2", "--rules", "3"]
    assert _run([*argv, "--recipe", recipe]) == 0
    assert f"recipe {recipe}" in capsys.readouterr().out.splitlines()[0]
    assert _run([*argv, "--recipe", recipe, "--json"]) == 0
    assert {r["recipe"] for r in json.loads(capsys.readouterr().out)} == {recipe}


def test_train_paper_recipe_reproduces_the_shipped_contour_model(tmp_path: Path) -> None:
    # README's command for rovapp/data/contour-fit2felm.json: the file must stay reproducible.
    root = Path(__file__).resolve().parents[2]
    out = tmp_path / "contour.json"
    argv = ["train", "--data", str(root / "data" / "sonar_788.csv"), "--model", "fit2felm"]
    assert _run([*argv, "--rules", "6", "--seed", "0", "--recipe", "paper", "--out", str(out)]) == 0
    shipped = json.loads((root / "rovapp" / "data" / "contour-fit2felm.json").read_text())
    fresh = json.loads(out.read_text())
    assert fresh["params"] == shipped["params"]
    assert fresh["training"]["recipe"] == "paper"
    assert fresh["training"]["params"]["solver"] == shipped["training"]["params"]["solver"]


def test_report_usage_errors(tmp_path: Path, csv_file: Path) -> None:
    with pytest.raises(UsageError, match="--folds"):
        _run(["report", "table2", "--data", str(csv_file), "--folds", "1"])
    with pytest.raises(UsageError, match="not a directory"):
        _run(["report", "table2", "--data", str(csv_file), "--plot", str(tmp_path / "nope")])
