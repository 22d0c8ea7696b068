"""Model files: exact round trip, and a clear error for every kind of bad file."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from rovapp.classifier import (
    EGT2FELMClassifier,
    ELMClassifier,
    FELMClassifier,
    FIT2FELMClassifier,
    IT2FELMKMClassifier,
    ModelFileError,
    load_model,
    save_model,
)
from rovapp.classifier.dataset import ANGLES_DEG, feature_name
from rovapp.classifier.synthetic import synthetic_sonar
from rovapp.errors import UsageError

NAMES = [feature_name(a) for a in ANGLES_DEG]


@pytest.fixture(scope="module")
def data() -> tuple[np.ndarray, np.ndarray]:
    X, y, _ = synthetic_sonar(160, seed=5)
    return X, y


@pytest.fixture
def saved(tmp_path: Path, data: tuple[np.ndarray, np.ndarray]) -> Path:
    X, y = data
    est = FIT2FELMClassifier(random_state=0).fit(X, y)
    path = tmp_path / "m.json"
    save_model(
        path,
        est.model_,
        estimator="FIT2FELMClassifier",
        feature_names=NAMES,
        angles_deg=ANGLES_DEG,
        training={"n_rules": 6},
        data_hash="ab" * 32,
    )
    return path


@pytest.mark.parametrize(
    "est",
    [
        ELMClassifier(random_state=0),
        FELMClassifier(random_state=0),
        FIT2FELMClassifier(random_state=0),
        IT2FELMKMClassifier(random_state=0),
        EGT2FELMClassifier(n_rules=3, maxiter=2, random_state=0),
    ],
    ids=lambda e: type(e).__name__,
)
def test_round_trip_predicts_identically(
    tmp_path: Path, data: tuple[np.ndarray, np.ndarray], est: object
) -> None:
    X, y = data
    est.fit(X, y)  # type: ignore[attr-defined]
    path = tmp_path / "m.json"
    save_model(path, est.model_, estimator=type(est).__name__, feature_names=NAMES)  # type: ignore[attr-defined]
    loaded = load_model(path, n_features=5)
    np.testing.assert_array_equal(loaded.decision_function(X), est.decision_function(X))  # type: ignore[attr-defined]
    np.testing.assert_array_equal(loaded.predict_proba(X), est.predict_proba(X))  # type: ignore[attr-defined]
    assert list(loaded.predict(X)) == list(est.predict(X))  # type: ignore[attr-defined]
    assert loaded.feature_names == tuple(NAMES)
    assert loaded.classes == (0, 1)


def test_metadata_is_kept(saved: Path) -> None:
    loaded = load_model(saved)
    assert loaded.estimator == "FIT2FELMClassifier"
    assert loaded.angles_deg == ANGLES_DEG
    assert loaded.training == {"n_rules": 6}
    assert loaded.data_hash == "ab" * 32
    doc = json.loads(saved.read_text())
    assert doc["format"] == "rovapp-classifier" and doc["version"] == 1


def _edit(path: Path, change) -> None:  # type: ignore[no-untyped-def]
    doc = json.loads(path.read_text())
    change(doc)
    path.write_text(json.dumps(doc))


def test_truncated_file(saved: Path) -> None:
    text = saved.read_text()
    saved.write_text(text[: len(text) // 2])
    with pytest.raises(ModelFileError, match="truncated"):
        load_model(saved)


def test_not_a_model_file(saved: Path) -> None:
    saved.write_text('{"hello": 1}')
    with pytest.raises(ModelFileError, match="not a rovapp-classifier model file"):
        load_model(saved)
    saved.write_bytes(b"\x80\x04\x95 pickle bytes")
    with pytest.raises(ModelFileError, match=r"cannot read|not a model file"):
        load_model(saved)


def test_wrong_version(saved: Path) -> None:
    _edit(saved, lambda d: d.update(version=2))
    with pytest.raises(ModelFileError, match="version 2"):
        load_model(saved)


def test_corrupted_value_fails_checksum(saved: Path) -> None:
    _edit(saved, lambda d: d["params"]["consequents"]["data"].__setitem__(0, 123.0))
    with pytest.raises(ModelFileError, match="checksum"):
        load_model(saved)


def _resign(doc: dict) -> None:  # type: ignore[type-arg]
    from rovapp.classifier.modelfile import _checksum

    doc["checksum"] = _checksum(doc)


def test_inconsistent_arrays_even_with_valid_checksum(saved: Path) -> None:
    def change(d: dict) -> None:  # type: ignore[type-arg]
        d["params"]["means"]["shape"] = [5, 6]
        _resign(d)

    _edit(saved, change)
    with pytest.raises(ModelFileError, match="inconsistent model parameters"):
        load_model(saved)


def test_wrong_feature_count(saved: Path) -> None:
    with pytest.raises(ModelFileError, match=r"expects 5 inputs.*got 4"):
        load_model(saved, n_features=4)

    def change(d: dict) -> None:  # type: ignore[type-arg]
        d["feature_names"] = d["feature_names"][:4]
        _resign(d)

    _edit(saved, change)
    with pytest.raises(ModelFileError, match="4 feature names"):
        load_model(saved)


def test_missing_file_and_error_types(tmp_path: Path) -> None:
    with pytest.raises(ModelFileError, match="cannot read") as info:
        load_model(tmp_path / "nope.json")
    # The CLI reports UsageError; the contour behaviour catches ValueError.
    assert isinstance(info.value, UsageError) and isinstance(info.value, ValueError)


def test_save_checks_feature_names(tmp_path: Path, data: tuple[np.ndarray, np.ndarray]) -> None:
    est = ELMClassifier(random_state=0).fit(*data)
    with pytest.raises(ModelFileError, match="3 feature names"):
        save_model(tmp_path / "m.json", est.model_, estimator="ELM", feature_names=NAMES[:3])
    assert not list(tmp_path.iterdir())
