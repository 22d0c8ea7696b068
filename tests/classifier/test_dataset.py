"""Sonar data-set CSV: round trip, sidecar, atomic write and every loader error."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from rovapp.classifier.dataset import (
    ANGLES_DEG,
    feature_name,
    load_sonar_csv,
    metadata_path,
    write_sonar_csv,
)
from rovapp.errors import UsageError

HEADER = "range_180_m,range_172_m,range_164_m,range_156_m,range_148_m,label,depth_m"


def _write(tmp_path: Path, body: str, header: str = HEADER) -> Path:
    path = tmp_path / "s.csv"
    path.write_text(header + "\n" + body, encoding="utf-8")
    return path


def test_feature_names() -> None:
    assert feature_name(180.0) == "range_180_m"
    assert feature_name(172.5) == "range_172.5_m"
    assert [feature_name(a) for a in ANGLES_DEG][-1] == "range_148_m"


def test_round_trip_with_provenance_and_metadata(tmp_path: Path) -> None:
    rng = np.random.default_rng(3)
    ranges = rng.uniform(0.3, 3.0, size=(6, 5))
    labels = np.array([0, 1, 1, 0, 1, 0])
    depth = rng.uniform(0.0, 2.0, size=6)
    prov = {"x_m": rng.uniform(size=6), "source": [f"sim:{i}" for i in range(6)]}
    path = tmp_path / "set.csv"
    write_sonar_csv(path, ranges, labels, depth, provenance=prov, metadata={"seed": 7})
    assert metadata_path(path).name == "set.meta.json"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["set.csv", "set.meta.json"]
    ds = load_sonar_csv(path)
    np.testing.assert_array_equal(ds.X, ranges)  # repr round-trips exactly
    np.testing.assert_array_equal(ds.y, labels)
    np.testing.assert_array_equal(ds.depth_m, depth)
    assert ds.X.dtype == np.float64 and ds.y.dtype == np.int64
    assert ds.angles_deg == ANGLES_DEG
    assert ds.feature_names[0] == "range_180_m"
    assert list(ds.provenance) == ["x_m", "source"]
    np.testing.assert_array_equal(ds.provenance["x_m"], prov["x_m"])
    assert ds.provenance["source"][2] == "sim:2"
    assert ds.metadata == {"seed": 7}
    assert len(ds.source_hash) == 64
    assert ds.n_samples == 6


def test_hash_changes_with_content(tmp_path: Path) -> None:
    a = _write(tmp_path, "1,1,1,1,1,0,0.5\n")
    h1 = load_sonar_csv(a).source_hash
    a.write_text(HEADER + "\n1,1,1,1,1.5,0,0.5\n", encoding="utf-8")
    assert load_sonar_csv(a).source_hash != h1


@pytest.mark.parametrize(
    ("body", "header", "match"),
    [
        ("1,1,1,1,1,0,0.5\n", "x,label,depth_m", r"line 1, column 1"),
        ("1,1,1,1,1,0,0.5\n", HEADER.replace("label", "lbl"), r"line 1, column 6.*'label'"),
        ("1,1,1,1,0,0.5\n", HEADER, r"line 2: expected 7 cells, got 6"),
        ("1,1,1,1,1,0,0.5\n1,1,nan,1,1,0,0.5\n", HEADER, r"line 3, column 'range_164_m'.*finite"),
        ("1,1,1,1,abc,0,0.5\n", HEADER, r"line 2, column 'range_148_m'.*not a number"),
        ("1,1,1,1,1200,0,0.5\n", HEADER, r"line 2, column 'range_148_m'.*units"),
        ("1,1,1,1,0.01,0,0.5\n", HEADER, r"outside the plausible"),
        ("1,1,1,1,1,2,0.5\n", HEADER, r"line 2, column 'label'.*got '2'"),
        ("1,1,1,1,1,0.0,0.5\n", HEADER, r"column 'label'"),
        ("1,1,1,1,1,0,inf\n", HEADER, r"line 2, column 'depth_m'.*finite"),
        ("", HEADER, r"no records"),
    ],
)
def test_loader_errors_name_file_line_column(
    tmp_path: Path, body: str, header: str, match: str
) -> None:
    path = _write(tmp_path, body, header)
    with pytest.raises(UsageError, match=match) as info:
        load_sonar_csv(path)
    assert str(path) in str(info.value)


def test_missing_and_empty_files(tmp_path: Path) -> None:
    with pytest.raises(UsageError, match="cannot read"):
        load_sonar_csv(tmp_path / "missing.csv")
    empty = tmp_path / "e.csv"
    empty.write_bytes(b"")
    with pytest.raises(UsageError, match="empty file"):
        load_sonar_csv(empty)


def test_bad_sidecar(tmp_path: Path) -> None:
    path = _write(tmp_path, "1,1,1,1,1,0,0.5\n")
    metadata_path(path).write_text("[1, 2", encoding="utf-8")
    with pytest.raises(UsageError, match=r"meta\.json"):
        load_sonar_csv(path)


def test_writer_validates(tmp_path: Path) -> None:
    ok = np.ones((2, 5))
    with pytest.raises(UsageError, match="shape"):
        write_sonar_csv(tmp_path / "a.csv", np.ones((2, 4)), np.zeros(2), np.zeros(2))
    with pytest.raises(UsageError, match="labels must be 0"):
        write_sonar_csv(tmp_path / "a.csv", ok, np.array([0, 3]), np.zeros(2))
    with pytest.raises(UsageError, match="finite"):
        write_sonar_csv(tmp_path / "a.csv", ok * np.nan, np.zeros(2), np.zeros(2))
    with pytest.raises(UsageError, match="clashes"):
        write_sonar_csv(
            tmp_path / "a.csv", ok, np.zeros(2), np.zeros(2), provenance={"label": [1, 2]}
        )
    with pytest.raises(UsageError, match="has 1 values"):
        write_sonar_csv(tmp_path / "a.csv", ok, np.zeros(2), np.zeros(2), provenance={"t_s": [1]})
    assert not list(tmp_path.iterdir())  # nothing half-written
