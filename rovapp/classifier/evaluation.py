"""Cross-validated comparison of the paper's models (Table II) and the model name registry."""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray
from sklearn.base import BaseEstimator, clone
from sklearn.model_selection import StratifiedKFold

from rovapp.classifier.base import RECIPES
from rovapp.classifier.egt2 import EGT2FELMClassifier
from rovapp.classifier.elm import ELMClassifier
from rovapp.classifier.felm import FELMClassifier, FIT2FELMClassifier, IT2FELMKMClassifier

__all__ = [
    "MODEL_NAMES",
    "RECIPES",
    "CVResult",
    "Row",
    "cross_validate_models",
    "make_estimator",
]

#: CLI names of the paper's five models, in Table II order.
MODEL_NAMES = ("egt2felm", "it2felm-km", "fit2felm", "felm", "elm")


def make_estimator(
    name: str,
    *,
    rules: int | None = None,
    random_state: int = 0,
    callback: Callable[[int, float], None] | None = None,
    recipe: str = "default",
) -> BaseEstimator:
    """A fresh estimator for a CLI model name.

    Args:
        name: one of :data:`MODEL_NAMES`.
        rules: number of rules of the fuzzy models (default 6, the paper's); for ``elm`` the
            number of hidden neurons is ``rules`` when given (else the recipe's: 200 by
            default, 40 for the paper).
        random_state: seed.
        callback: progress callback for EGT2-FELM's generations.
        recipe: ``"default"`` or ``"paper"`` (:data:`rovapp.classifier.base.RECIPES`).

    Raises:
        ValueError: unknown name or recipe.
    """
    if recipe not in RECIPES:
        raise ValueError(f"unknown recipe {recipe!r}; expected one of {', '.join(RECIPES)}")
    size: dict[str, Any] = {}
    if name == "elm":
        size = {} if rules is None else {"n_hidden": int(rules)}
        return ELMClassifier.recipe(recipe, **size, random_state=random_state)
    size = {"n_rules": 6 if rules is None else int(rules)}
    if name == "felm":
        return FELMClassifier.recipe(recipe, **size, random_state=random_state)
    if name == "fit2felm":
        return FIT2FELMClassifier.recipe(recipe, **size, random_state=random_state)
    if name == "it2felm-km":
        return IT2FELMKMClassifier.recipe(recipe, **size, random_state=random_state)
    if name == "egt2felm":
        return EGT2FELMClassifier.recipe(
            recipe, **size, callback=callback, random_state=random_state
        )
    raise ValueError(f"unknown model {name!r}; expected one of {', '.join(MODEL_NAMES)}")


@dataclass(frozen=True)
class Row:
    """One line of the Table-II-style report (means over folds)."""

    model: str
    train_acc: float
    train_time_s: float
    test_acc: float
    test_acc_std: float
    predict_us: float

    def as_dict(self) -> dict[str, object]:
        """The row as the JSON object of ``rovapp report table2 --json``."""
        return asdict(self)


@dataclass
class CVResult:
    """Report rows plus the pooled out-of-fold predictions of every model."""

    rows: list[Row]
    y_true: NDArray[np.int64]
    oof_pred: dict[str, NDArray[np.int64]] = field(default_factory=dict)


def cross_validate_models(
    estimators: Sequence[tuple[str, BaseEstimator]],
    X: NDArray[np.float64],
    y: NDArray[np.int64],
    *,
    folds: int = 5,
    seed: int = 0,
    progress: Callable[[str, int], None] | None = None,
) -> CVResult:
    """Stratified k-fold CV of several estimators on the same folds.

    Args:
        estimators: (name, unfitted estimator) pairs; each fold fits a clone.
        X: features, (P, N).
        y: labels, (P,).
        folds: number of folds.
        seed: shuffling seed of the folds.
        progress: called as ``progress(model, fold)`` before each fit.

    Returns:
        The rows (train/test accuracy, fit seconds and predict µs per sample, averaged over
        folds) and out-of-fold predictions.
    """
    splitter = StratifiedKFold(n_splits=folds, shuffle=True, random_state=seed)
    splits = list(splitter.split(X, y))
    result = CVResult(rows=[], y_true=np.asarray(y))
    for name, est in estimators:
        train_acc, test_acc, fit_s, pred_us = [], [], [], []
        oof = np.empty_like(np.asarray(y))
        for k, (tr, te) in enumerate(splits):
            if progress is not None:
                progress(name, k)
            model = clone(est)
            t0 = time.perf_counter()
            model.fit(X[tr], y[tr])
            fit_s.append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            pred = model.predict(X[te])
            pred_us.append((time.perf_counter() - t0) / len(te) * 1e6)
            oof[te] = pred
            test_acc.append(float(np.mean(pred == y[te])))
            train_acc.append(float(np.mean(model.predict(X[tr]) == y[tr])))
        result.oof_pred[name] = oof
        result.rows.append(
            Row(
                model=name,
                train_acc=float(np.mean(train_acc)),
                train_time_s=float(np.mean(fit_s)),
                test_acc=float(np.mean(test_acc)),
                test_acc_std=float(np.std(test_acc)),
                predict_us=float(np.mean(pred_us)),
            )
        )
    return result
