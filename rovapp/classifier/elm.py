"""Extreme learning machine baseline (Huang, Zhu & Siew 2006)."""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from rovapp.classifier.base import BaseClassifier
from rovapp.classifier.models import ELMModel
from rovapp.classifier.training import select_ridge_alpha, solve_least_squares

__all__ = ["ELMClassifier"]

Array = NDArray[np.float64]

_INPUT_SCALES = ("fan_in", "unit")


class ELMClassifier(BaseClassifier):
    """Single-hidden-layer sigmoid network with random input weights and LS output weights.

    W and b are drawn from U(−1, 1) on standardised inputs (W divided by sqrt(N/3) with
    ``input_scale="fan_in"``); the output weights solve the ridge system with the strength of
    lowest leave-one-out error (``solver="auto"``), β = H⁺T (``"pinv"``) or ridge with
    ``alpha``. ``ELMClassifier.recipe("paper")`` is Huang et al.'s: 40 neurons, unit
    weights, H⁺T.

    Args:
        n_hidden: number of hidden neurons L.
        input_scale: ``"fan_in"`` (pre-activations of unit variance whatever N) or ``"unit"``
            (U(−1, 1) weights: most sigmoids saturate with tens of inputs).
        solver: ``"auto"`` (ridge strength by leave-one-out error), ``"pinv"`` (Moore–Penrose)
            or ``"ridge"``.
        alpha: ridge strength, used with ``solver="ridge"``.
        random_state: seed or RandomState for the random hidden layer.
    """

    PAPER_PARAMS: ClassVar[dict[str, Any]] = {
        "n_hidden": 40,
        "input_scale": "unit",
        "solver": "pinv",
    }

    def __init__(
        self,
        n_hidden: int = 200,
        input_scale: str = "fan_in",
        solver: str = "auto",
        alpha: float = 1e-3,
        random_state: int | np.random.RandomState | None = None,
    ) -> None:
        self.n_hidden = n_hidden
        self.input_scale = input_scale
        self.solver = solver
        self.alpha = alpha
        self.random_state = random_state

    def _fit_model(
        self,
        Z: Array,
        T: Array,
        rng: np.random.RandomState,
        standardise: tuple[Array, Array],
        classes: tuple[object, ...],
    ) -> ELMModel:
        if int(self.n_hidden) < 1:
            raise ValueError(f"n_hidden must be >= 1, got {self.n_hidden}")
        if self.input_scale not in _INPUT_SCALES:
            raise ValueError(
                f"input_scale must be one of {_INPUT_SCALES}, got {self.input_scale!r}"
            )
        alpha = self._ridge()
        n = Z.shape[1]
        # U(−1, 1) weights on N standardised inputs give pre-activations of variance N/3: with
        # tens of inputs most sigmoids saturate. "fan_in" divides by sqrt(N/3) (variance 1).
        gain = 1.0 if self.input_scale == "unit" else 1.0 / np.sqrt(max(n, 1) / 3.0)
        W = gain * rng.uniform(-1.0, 1.0, size=(n, int(self.n_hidden)))
        b = rng.uniform(-1.0, 1.0, size=int(self.n_hidden))
        model = ELMModel(standardise[0], standardise[1], classes, W, b, np.zeros((W.shape[1], 1)))
        hidden = model.hidden(Z)
        self.alpha_ = select_ridge_alpha(hidden, T) if alpha is None else alpha
        beta = solve_least_squares(hidden, T, self.alpha_)
        return ELMModel(standardise[0], standardise[1], classes, W, b, beta)
