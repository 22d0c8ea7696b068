"""Extreme learning machine baseline (Huang, Zhu & Siew 2006)."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from rovapp.classifier.base import BaseClassifier
from rovapp.classifier.models import ELMModel
from rovapp.classifier.training import select_ridge_alpha, solve_least_squares

__all__ = ["ELMClassifier"]

Array = NDArray[np.float64]


class ELMClassifier(BaseClassifier):
    """Single-hidden-layer sigmoid network with random input weights and LS output weights.

    W and b are drawn from U(−1, 1) on standardised inputs; the output weights solve
    β = H⁺T (``solver="pinv"``) or the ridge system (``solver="ridge"``, strength ``alpha``).

    Args:
        n_hidden: number of hidden neurons L.
        solver: ``"pinv"`` (Moore–Penrose), ``"ridge"`` or ``"auto"`` (ridge strength by
            leave-one-out error).
        alpha: ridge strength, used with ``solver="ridge"``.
        random_state: seed or RandomState for the random hidden layer.
    """

    def __init__(
        self,
        n_hidden: int = 40,
        solver: str = "pinv",
        alpha: float = 1e-3,
        random_state: int | np.random.RandomState | None = None,
    ) -> None:
        self.n_hidden = n_hidden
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
        alpha = self._ridge()
        n = Z.shape[1]
        W = rng.uniform(-1.0, 1.0, size=(n, int(self.n_hidden)))
        b = rng.uniform(-1.0, 1.0, size=int(self.n_hidden))
        model = ELMModel(standardise[0], standardise[1], classes, W, b, np.zeros((W.shape[1], 1)))
        hidden = model.hidden(Z)
        self.alpha_ = select_ridge_alpha(hidden, T) if alpha is None else alpha
        beta = solve_least_squares(hidden, T, self.alpha_)
        return ELMModel(standardise[0], standardise[1], classes, W, b, beta)
