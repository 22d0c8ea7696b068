"""Data-set generation: protocol, determinism, the command handler and the shipped file."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import pytest

from rovapp.classifier.dataset import load_sonar_csv, metadata_path
from rovapp.commands.dataset import run_generate
from rovapp.errors import UsageError
from rovapp.sim.dataset import DatasetSpec, GeneratedDataset, generate_dataset

REPO = Path(__file__).resolve().parents[2]
SHIPPED = REPO / "data" / "sonar_788.csv"


@pytest.fixture(scope="module")
def small() -> GeneratedDataset:
    return generate_dataset(DatasetSpec(records=120, seed=5))


def test_shapes_labels_and_plausible_ranges(small: GeneratedDataset) -> None:
    ds = small
    assert ds.ranges_m.shape == (120, 5)
    assert ds.angles_deg == (180.0, 172.0, 164.0, 156.0, 148.0)
    assert set(np.unique(ds.labels)) == {0, 1}
    r = ds.ranges_m
    assert np.all((r > 0.3) & (r < 3.0))
    assert np.all((ds.depth_m > 0.0) & (ds.depth_m < 3.5))
    assert len(ds.provenance["source"]) == 120


def test_geometry_of_wall_and_corner_records(small: GeneratedDataset) -> None:
    ds = small
    ratio = ds.ranges_m[:, 4] / ds.ranges_m[:, 0]
    wall = ratio[ds.labels == 0]
    corner = ratio[ds.labels == 1]
    # Along a straight wall r(148°) ≈ r(180°)/cos 32° = 1.18 r(180°); the next wall cuts it short.
    assert np.median(wall) == pytest.approx(1.0 / np.cos(np.radians(32.0)), abs=0.05)
    assert np.median(corner) < np.median(wall) - 0.05


def test_same_seed_same_records_other_seed_differs() -> None:
    a = generate_dataset(DatasetSpec(records=30, seed=9))
    b = generate_dataset(DatasetSpec(records=30, seed=9))
    c = generate_dataset(DatasetSpec(records=30, seed=10))
    assert np.array_equal(a.ranges_m, b.ranges_m)
    assert not np.array_equal(a.ranges_m, c.ranges_m)


def test_command_writes_loadable_csv_and_metadata(tmp_path: Path) -> None:
    out = tmp_path / "s.csv"
    assert run_generate(argparse.Namespace(out=str(out), records=40, seed=2)) == 0
    ds = load_sonar_csv(out)
    assert ds.n_samples == 40
    meta = json.loads(metadata_path(out).read_text())
    assert meta["seed"] == 2
    assert meta["command"].endswith("--records 40 --seed 2")
    assert {"noise", "geometry", "version", "protocol"} <= set(meta)


@pytest.mark.parametrize(
    ("records", "out", "match"),
    [(5, "x.csv", "records"), (50, "missing/x.csv", "does not exist")],
)
def test_command_usage_errors(tmp_path: Path, records: int, out: str, match: str) -> None:
    with pytest.raises(UsageError, match=match):
        run_generate(argparse.Namespace(out=str(tmp_path / out), records=records, seed=0))


def test_shipped_dataset_is_reproducible_from_its_seed(tmp_path: Path) -> None:
    shipped = load_sonar_csv(SHIPPED)
    assert shipped.n_samples == 788
    assert 0.35 < shipped.y.mean() < 0.65  # about half each
    seed = int(shipped.metadata["seed"])  # type: ignore[call-overload]
    out = tmp_path / "again.csv"
    assert run_generate(argparse.Namespace(out=str(out), records=788, seed=seed)) == 0
    again = load_sonar_csv(out)
    # Not byte equality: numpy's SIMD exp/log may differ in the last bit between CPUs.
    assert np.array_equal(again.y, shipped.y)
    assert np.allclose(again.X, shipped.X, rtol=0.0, atol=1e-6)
    assert np.allclose(again.depth_m, shipped.depth_m, rtol=0.0, atol=1e-6)


def test_register_wires_arguments_and_handler(tmp_path: Path) -> None:
    from rovapp.commands import dataset as command

    parser = argparse.ArgumentParser(prog="rovapp")
    command.register(parser.add_subparsers(dest="command"))
    out = tmp_path / "d.csv"
    args = parser.parse_args(["dataset", "generate", "--out", str(out), "--records", "20"])
    assert (args.records, args.seed) == (20, 0)
    assert args.handler(args) == 0
    assert load_sonar_csv(out).n_samples == 20
    with pytest.raises(SystemExit):
        parser.parse_args(["dataset", "generate"])  # --out is required
