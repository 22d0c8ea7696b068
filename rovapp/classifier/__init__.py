"""Sonar wall/corner classifiers (FIT2-FELM and the paper's baselines), model files, data set.

The scikit-learn estimators are imported lazily, on first attribute access, so that the data
set module (used by the simulator) and the model-file loader (used on board by the contour
behaviour) work without importing scikit-learn.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from rovapp.classifier.dataset import (
    ANGLES_DEG,
    SonarDataset,
    feature_name,
    load_sonar_csv,
    write_sonar_csv,
)
from rovapp.classifier.modelfile import LoadedModel, ModelFileError, load_model, save_model
from rovapp.classifier.models import ELMModel, TSKModel

if TYPE_CHECKING:
    from rovapp.classifier.egt2 import EGT2FELMClassifier
    from rovapp.classifier.elm import ELMClassifier
    from rovapp.classifier.felm import FELMClassifier, FIT2FELMClassifier, IT2FELMKMClassifier

__all__ = [
    "ANGLES_DEG",
    "EGT2FELMClassifier",
    "ELMClassifier",
    "ELMModel",
    "FELMClassifier",
    "FIT2FELMClassifier",
    "IT2FELMKMClassifier",
    "LoadedModel",
    "ModelFileError",
    "SonarDataset",
    "TSKModel",
    "feature_name",
    "load_model",
    "load_sonar_csv",
    "save_model",
    "write_sonar_csv",
]

_LAZY = {
    "EGT2FELMClassifier": "rovapp.classifier.egt2",
    "ELMClassifier": "rovapp.classifier.elm",
    "FELMClassifier": "rovapp.classifier.felm",
    "FIT2FELMClassifier": "rovapp.classifier.felm",
    "IT2FELMKMClassifier": "rovapp.classifier.felm",
}


def __getattr__(name: str) -> Any:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'rovapp.classifier' has no attribute {name!r}")
    return getattr(importlib.import_module(module), name)
