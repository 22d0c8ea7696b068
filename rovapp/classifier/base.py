"""The scikit-learn side shared by every classifier: validation, targets, prediction.

Subclasses implement ``_fit_model(Z, T, rng)`` returning a :mod:`rovapp.classifier.models`
model; this base standardises the inputs, encodes the targets and forwards prediction to the
model, so the estimator and a model loaded from file predict identically.
"""

from __future__ import annotations

from typing import Any, ClassVar, Self

import numpy as np
from numpy.typing import ArrayLike, NDArray
from sklearn.base import BaseEstimator, ClassifierMixin
from sklearn.utils import check_random_state
from sklearn.utils.multiclass import check_classification_targets
from sklearn.utils.validation import check_is_fitted, validate_data

from rovapp.classifier.models import ELMModel, TSKModel

__all__ = [
    "CONJUNCTIONS",
    "RECIPES",
    "BaseClassifier",
    "check_conjunction",
    "conjunction_scale",
    "encode_targets",
    "random_centres",
]

Array = NDArray[np.float64]

_SOLVERS = ("pinv", "ridge", "auto")

#: Named parameter sets: ``"default"`` (the constructor defaults, measured to work on real data
#: of any dimension) and ``"paper"`` (each class's ``PAPER_PARAMS``: pseudo-inverse, product
#: t-norm, the settings of the shipped contour model).
RECIPES = ("default", "paper")

#: How a rule combines its N membership grades: ``"product"`` (the paper's product t-norm) or
#: ``"mean"`` (the geometric mean of the grades, i.e. the per-dimension mean of log grades).
CONJUNCTIONS = ("mean", "product")


def check_conjunction(conjunction: object) -> str:
    """``conjunction`` if it is one of :data:`CONJUNCTIONS`, else ValueError."""
    if conjunction not in CONJUNCTIONS:
        raise ValueError(f"conjunction must be one of {CONJUNCTIONS}, got {conjunction!r}")
    return str(conjunction)


def conjunction_scale(conjunction: object, n_features: int) -> tuple[float, int]:
    """Width multiplier and effective input count of a conjunction over ``n_features`` inputs.

    The geometric mean of N Gaussian grades of width σ is the product of N grades of width
    σ·sqrt(N): the log firing −½ Σ_d (x_d − m_d)²/σ_d², divided by N. So ``"mean"`` is run as
    ``"product"`` with widths × sqrt(N), and model files and inference are the same for both.
    Its log firings are an average, O(1) whatever N, and it counts as one input (N_eff = 1) for
    the width uncertainty σ2 = σ1·sqrt(1 + κ/N_eff).

    Returns:
        ``(width multiplier, N_eff)``: ``(sqrt(N), 1)`` for ``"mean"``, ``(1, N)`` for
        ``"product"``.
    """
    if check_conjunction(conjunction) == "mean":
        return float(np.sqrt(n_features)), 1
    return 1.0, n_features


def encode_targets(y_index: NDArray[np.intp], n_classes: int) -> Array:
    """±1 targets: one column for two classes (+1 = class 1), else one column per class."""
    if n_classes == 2:
        return np.where(y_index == 1, 1.0, -1.0)[:, None]
    t = -np.ones((y_index.shape[0], n_classes))
    t[np.arange(y_index.shape[0]), y_index] = 1.0
    return t


def random_centres(Z: Array, n_rules: int, rng: np.random.RandomState) -> Array:
    """Rule centres drawn from the training rows (with replacement only if too few rows)."""
    replace = Z.shape[0] < n_rules
    idx = rng.choice(Z.shape[0], size=n_rules, replace=replace)
    centres: Array = Z[idx].copy()
    return centres


class BaseClassifier(ClassifierMixin, BaseEstimator):  # type: ignore[misc]
    """Common fit/predict plumbing; not used directly."""

    #: Parameters that turn the defaults into the paper's recipe (see :data:`RECIPES`).
    PAPER_PARAMS: ClassVar[dict[str, Any]] = {}

    model_: TSKModel | ELMModel

    @classmethod
    def recipe(cls, name: str = "default", **params: Any) -> Self:
        """An estimator with the parameters of a named recipe, overridden by ``params``.

        ``cls.recipe("paper", random_state=0)`` is ``cls(**cls.PAPER_PARAMS, random_state=0)``;
        ``cls.recipe("default", ...)`` is ``cls(...)``. The result is an ordinary estimator:
        ``get_params`` shows every value, so clones and model files record the recipe.

        Raises:
            ValueError: unknown recipe name.
        """
        if name not in RECIPES:
            raise ValueError(f"recipe must be one of {RECIPES}, got {name!r}")
        base = dict(cls.PAPER_PARAMS) if name == "paper" else {}
        return cls(**(base | params))

    def _fit_model(
        self,
        Z: Array,
        T: Array,
        rng: np.random.RandomState,
        standardise: tuple[Array, Array],
        classes: tuple[object, ...],
    ) -> TSKModel | ELMModel:
        raise NotImplementedError

    def _ridge(self) -> float | None:
        """Ridge strength for the solver: 0 for pinv, ``alpha`` for ridge, None for auto."""
        solver: str = getattr(self, "solver", "pinv")
        if solver not in _SOLVERS:
            raise ValueError(f"solver must be one of {_SOLVERS}, got {solver!r}")
        alpha = float(getattr(self, "alpha", 0.0))
        if solver == "ridge" and not alpha > 0:
            raise ValueError(f"solver='ridge' needs alpha > 0, got {alpha}")
        if solver == "auto":
            return None
        return alpha if solver == "ridge" else 0.0

    def fit(self, X: ArrayLike, y: ArrayLike) -> BaseClassifier:
        """Train on X (n_samples, n_features) and labels y (n_samples,).

        Returns:
            self.

        Raises:
            ValueError: invalid data or parameters, or fewer than two classes.
        """
        Xv, y = validate_data(self, X, y, dtype=np.float64)
        X = np.asarray(Xv, dtype=np.float64)
        check_classification_targets(y)
        classes, y_index = np.unique(y, return_inverse=True)
        if classes.shape[0] < 2:
            raise ValueError(
                f"{type(self).__name__} needs samples of at least 2 classes; got 1 class"
            )
        self.classes_ = classes
        mean = X.mean(axis=0)
        scale = X.std(axis=0)
        # A constant feature carries no information; scale 1 keeps it finite.
        scale = np.where(scale > 1e-12 * (1.0 + np.abs(mean)), scale, 1.0)
        Z = (X - mean) / scale
        rng = check_random_state(getattr(self, "random_state", None))
        T = encode_targets(y_index, classes.shape[0])
        self.model_ = self._fit_model(Z, T, rng, (mean, scale), tuple(classes.tolist()))
        return self

    def decision_function(self, X: ArrayLike) -> Array:
        """Raw outputs: (n_samples,) for two classes (positive = ``classes_[1]``).

        More than two classes give (n_samples, n_classes).
        """
        check_is_fitted(self)
        X = validate_data(self, X, reset=False, dtype=np.float64)
        return self.model_.decision_function(X)

    def predict_proba(self, X: ArrayLike) -> Array:
        """Class probabilities, (n_samples, n_classes), monotone in the decision function."""
        check_is_fitted(self)
        X = validate_data(self, X, reset=False, dtype=np.float64)
        return self.model_.predict_proba(X)

    def predict(self, X: ArrayLike) -> NDArray[Any]:
        """Predicted labels, (n_samples,), drawn from ``classes_``."""
        scores = self.decision_function(X)
        idx = (scores > 0).astype(np.intp) if scores.ndim == 1 else np.argmax(scores, axis=1)
        out: NDArray[Any] = self.classes_[idx]
        return out
