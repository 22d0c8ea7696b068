"""Model files: versioned, inspectable JSON (never pickle), with integrity checks.

A model file is one UTF-8 JSON object::

    {"format": "rovapp-classifier", "version": 1, "kind": "tsk" | "elm",
     "estimator": "FIT2FELMClassifier", "classes": [0, 1],
     "feature_names": ["range_180_m", ...], "angles_deg": [180.0, ...],
     "params": {<array name>: {"shape": [...], "data": [...]}, "bias": true, "reducer": "sc"},
     "training": {...}, "data_hash": "<sha256 of the training CSV>",
     "checksum": "<sha256 of the canonical JSON of everything above>"}

Floats are written with Python's shortest round-trip repr, so a loaded model predicts exactly
what the saved one did. Loading never executes anything from the file: it parses JSON, checks
the format, version and checksum, and rebuilds the arrays with shape checks.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import tempfile
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from rovapp.classifier.models import ELMModel, TSKModel
from rovapp.errors import UsageError

__all__ = [
    "FORMAT",
    "VERSION",
    "LoadedModel",
    "ModelFileError",
    "load_model",
    "save_model",
]

FORMAT = "rovapp-classifier"
VERSION = 1

_TSK_ARRAYS = (
    "x_mean",
    "x_scale",
    "means",
    "sigma_lower",
    "sigma_upper",
    "plane_weights",
    "consequents",
)
_ELM_ARRAYS = ("x_mean", "x_scale", "input_weights", "hidden_bias", "output_weights")


class ModelFileError(UsageError, ValueError):
    """A model file is unreadable, corrupt, of another version or does not fit the data."""


@dataclass(frozen=True)
class LoadedModel:
    """A model read from file: the numpy model plus what the file says about it.

    Attributes:
        model: the inference model.
        estimator: name of the estimator class that trained it.
        feature_names: input columns, in order.
        angles_deg: sonar beam angle of each input (empty if not a sonar model).
        training: training metadata (hyperparameters, date, CV figures, …).
        data_hash: sha256 of the training data file ("" if unknown).
    """

    model: TSKModel | ELMModel
    estimator: str
    feature_names: tuple[str, ...]
    angles_deg: tuple[float, ...] = ()
    training: dict[str, Any] = field(default_factory=dict)
    data_hash: str = ""

    @property
    def classes(self) -> tuple[object, ...]:
        """Class labels, in output order."""
        return self.model.classes

    def decision_function(self, X: ArrayLike) -> NDArray[np.float64]:
        """Raw outputs (see :meth:`TSKModel.decision_function`)."""
        return self.model.decision_function(X)

    def predict_proba(self, X: ArrayLike) -> NDArray[np.float64]:
        """Class probabilities, (P, C)."""
        return self.model.predict_proba(X)

    def predict(self, X: ArrayLike) -> NDArray[np.object_]:
        """Predicted labels, (P,)."""
        return self.model.predict(X)


def _array_json(a: NDArray[np.float64]) -> dict[str, Any]:
    return {"shape": list(a.shape), "data": [float(v) for v in a.ravel()]}


def _checksum(doc: Mapping[str, Any]) -> str:
    body = {k: v for k, v in doc.items() if k != "checksum"}
    text = json.dumps(body, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def _json_scalar(value: object) -> object:
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, bool | int | float | str) or value is None:
        return value
    raise ModelFileError(f"class label {value!r} cannot be stored in a model file")


def save_model(
    path: Path,
    model: TSKModel | ELMModel,
    *,
    estimator: str,
    feature_names: Sequence[str],
    angles_deg: Sequence[float] = (),
    training: Mapping[str, object] | None = None,
    data_hash: str = "",
) -> None:
    """Write a model file atomically (temporary file + rename).

    Args:
        path: destination.
        model: the fitted model (an estimator's ``model_``).
        estimator: name of the estimator class.
        feature_names: one name per input column.
        angles_deg: sonar beam angle per input, if any.
        training: JSON-serialisable training metadata.
        data_hash: sha256 of the training data file.

    Raises:
        ModelFileError: feature names do not match the model, or metadata is not JSON.
    """
    path = Path(path)
    if len(feature_names) != model.n_features:
        raise ModelFileError(
            f"{path}: {len(feature_names)} feature names for a model of {model.n_features} inputs"
        )
    if isinstance(model, TSKModel):
        kind = "tsk"
        params: dict[str, Any] = {n: _array_json(getattr(model, n)) for n in _TSK_ARRAYS}
        params.update(bias=bool(model.bias), reducer=model.reducer)
    else:
        kind = "elm"
        params = {n: _array_json(getattr(model, n)) for n in _ELM_ARRAYS}
    doc: dict[str, Any] = {
        "format": FORMAT,
        "version": VERSION,
        "kind": kind,
        "estimator": estimator,
        "classes": [_json_scalar(c) for c in model.classes],
        "feature_names": list(feature_names),
        "angles_deg": [float(a) for a in angles_deg],
        "params": params,
        "training": dict(training or {}),
        "data_hash": data_hash,
    }
    try:
        doc["checksum"] = _checksum(doc)
        text = json.dumps(doc, indent=1, allow_nan=False) + "\n"
    except (TypeError, ValueError) as exc:
        raise ModelFileError(f"{path}: model or metadata is not JSON-serialisable: {exc}") from None
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(text)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _array(path: Path, params: Mapping[str, Any], name: str) -> NDArray[np.float64]:
    entry = params.get(name)
    if not isinstance(entry, dict) or "shape" not in entry or "data" not in entry:
        raise ModelFileError(f"{path}: params.{name} is missing or not an array")
    shape, data = entry["shape"], entry["data"]
    if not (isinstance(shape, list) and all(isinstance(s, int) and s >= 0 for s in shape)):
        raise ModelFileError(f"{path}: params.{name}.shape is not a list of sizes")
    if not isinstance(data, list) or len(data) != math.prod(shape):
        raise ModelFileError(f"{path}: params.{name} holds {len(data)} values for shape {shape}")
    try:
        arr = np.array(data, dtype=np.float64).reshape(shape)
    except (TypeError, ValueError):
        raise ModelFileError(f"{path}: params.{name} holds non-numeric values") from None
    if not np.all(np.isfinite(arr)):
        raise ModelFileError(f"{path}: params.{name} holds non-finite values")
    return arr


def load_model(path: Path, *, n_features: int | None = None) -> LoadedModel:
    """Read and validate a model file.

    Args:
        path: the model file.
        n_features: if given, the number of inputs the caller will feed; a different count is
            an error.

    Returns:
        The model and its metadata.

    Raises:
        ModelFileError: unreadable, not JSON (e.g. truncated), wrong format or version,
            checksum mismatch (corrupted or hand-edited), inconsistent arrays, or a feature count
            other than ``n_features``.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ModelFileError(f"{path}: cannot read model file: {exc}") from None
    try:
        doc = json.loads(text)
    except ValueError as exc:
        raise ModelFileError(
            f"{path}: not a model file (invalid or truncated JSON: {exc})"
        ) from None
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        raise ModelFileError(f"{path}: not a {FORMAT} model file")
    if doc.get("version") != VERSION:
        raise ModelFileError(
            f"{path}: model file version {doc.get('version')!r}; "
            f"this rovapp reads version {VERSION}"
        )
    if doc.get("checksum") != _checksum(doc):
        raise ModelFileError(f"{path}: checksum mismatch: the file is corrupted or was edited")
    params = doc.get("params")
    names = doc.get("feature_names")
    classes = doc.get("classes")
    if not isinstance(params, dict) or not isinstance(names, list) or not isinstance(classes, list):
        raise ModelFileError(f"{path}: params, feature_names or classes missing")
    common = (tuple(classes),)
    try:
        if doc.get("kind") == "tsk":
            arrays = {n: _array(path, params, n) for n in _TSK_ARRAYS}
            model: TSKModel | ELMModel = TSKModel(
                arrays["x_mean"],
                arrays["x_scale"],
                *common,
                arrays["means"],
                arrays["sigma_lower"],
                arrays["sigma_upper"],
                arrays["plane_weights"],
                arrays["consequents"],
                bool(params.get("bias")),
                str(params.get("reducer")),
            )
        elif doc.get("kind") == "elm":
            arrays = {n: _array(path, params, n) for n in _ELM_ARRAYS}
            model = ELMModel(
                arrays["x_mean"],
                arrays["x_scale"],
                *common,
                arrays["input_weights"],
                arrays["hidden_bias"],
                arrays["output_weights"],
            )
        else:
            raise ModelFileError(f"{path}: unknown model kind {doc.get('kind')!r}")
    except (ValueError, IndexError) as exc:
        if isinstance(exc, ModelFileError):
            raise
        raise ModelFileError(f"{path}: inconsistent model parameters: {exc}") from None
    if len(names) != model.n_features:
        raise ModelFileError(
            f"{path}: {len(names)} feature names for a model of {model.n_features} inputs"
        )
    if n_features is not None and n_features != model.n_features:
        raise ModelFileError(
            f"{path}: model expects {model.n_features} inputs ({', '.join(map(str, names))}), "
            f"got {n_features}"
        )
    n_out = (
        model.consequents.shape[0]
        if isinstance(model, TSKModel)
        else (model.output_weights.shape[1])
    )
    if len(classes) < 2 or n_out != (1 if len(classes) == 2 else len(classes)):
        raise ModelFileError(f"{path}: {len(classes)} classes do not match {n_out} model outputs")
    angles = doc.get("angles_deg") or []
    training = doc.get("training") or {}
    return LoadedModel(
        model=model,
        estimator=str(doc.get("estimator", "")),
        feature_names=tuple(str(n) for n in names),
        angles_deg=tuple(float(a) for a in angles),
        training=dict(training) if isinstance(training, dict) else {},
        data_hash=str(doc.get("data_hash", "")),
    )
