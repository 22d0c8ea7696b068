"""EGT2-FELM: general type-2 fuzzy ELM with antecedents searched by differential evolution.

Each antecedent is a general type-2 Gaussian set: primary MFs with fixed mean m and a width σ ∈
[σ1, σ2], and a triangular secondary MF over σ with its apex at σ_c = (σ1 + σ2)/2. The α-plane
at level α is the interval type-2 set with widths [σ_c − (1−α)(σ_c − σ1), σ_c + (1−α)(σ2 −
σ_c)]. The system's output is the α-weighted mean of the planes' SC-reduced outputs (α-plane
representation, Mendel–Liu–Zhai 2009; Wagner–Hagras zSlices), which is still linear in the
consequents, so each candidate's consequents are solved ELM-style.

scipy's differential evolution searches the centres (within the training range), one log apex
width per rule (inputs are standardised, so one width per rule is a reasonable shape; a width
per rule and dimension would double the search space) and a global FOU κ, with σ1,2 = σ_c · (1 ∓
h), h = κ/(κ + 2N), so that σ2/σ1 grows like the IT2 models' sqrt(1 + κ/N). A candidate's
fitness is the SC mean squared error on a held-out part of the training data, its consequents
solved on the rest with the Nie–Tan weights; the winner's consequents are then refit on all
training data.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import differential_evolution

from rovapp.classifier.base import (
    BaseClassifier,
    check_conjunction,
    conjunction_scale,
    random_centres,
)
from rovapp.classifier.felm import firings_of
from rovapp.classifier.models import TSKModel
from rovapp.classifier.training import fit_consequents, predict_outputs

__all__ = ["EGT2FELMClassifier"]

Array = NDArray[np.float64]


def _planes(n_planes: int) -> Array:
    """α levels 1/K, 2/K, …, 1 (an α = 0 plane would get weight 0)."""
    return np.arange(1, n_planes + 1) / n_planes


def _plane_widths(sigma_c: Array, half: Array, alphas: Array) -> tuple[Array, Array]:
    """(K, M, N) lower and upper widths of the α-planes of sets with apex σ_c, spread ±h·σ_c."""
    spread = (1.0 - alphas)[:, None, None] * half * sigma_c
    return sigma_c - spread, sigma_c + spread


class EGT2FELMClassifier(BaseClassifier):
    """Evolutionary general type-2 fuzzy ELM (α-planes + differential evolution).

    Args:
        n_rules: number of rules M.
        n_planes: number of α-planes K.
        conjunction: ``"mean"`` (geometric mean of the grades: widths × sqrt(N), N_eff = 1) or
            ``"product"`` (the paper's product t-norm); see :class:`FIT2FELMClassifier`.
        bias: consequents with a constant term.
        solver: ``"auto"``, ``"pinv"`` or ``"ridge"`` (see :class:`FIT2FELMClassifier`).
        alpha: ridge strength for ``solver="ridge"``.
        maxiter: differential-evolution generations.
        popsize: population size multiplier (scipy's ``popsize``: popsize × dimensions).
        holdout: fraction of the training data used for the fitness.
        n_refits: SC switch-point refits of the final consequents (see
            :mod:`rovapp.classifier.training`).
        callback: called as ``callback(generation, best_fitness)`` after every generation, for
            progress reporting; not part of the model.
        random_state: seed or RandomState (initial population, holdout split).
    """

    PAPER_PARAMS: ClassVar[dict[str, Any]] = {"conjunction": "product", "solver": "pinv"}

    def __init__(
        self,
        n_rules: int = 6,
        n_planes: int = 3,
        conjunction: str = "mean",
        bias: bool = True,
        solver: str = "auto",
        alpha: float = 1e-6,
        maxiter: int = 10,
        popsize: int = 1,
        holdout: float = 0.25,
        n_refits: int = 1,
        callback: Callable[[int, float], None] | None = None,
        random_state: int | np.random.RandomState | None = None,
    ) -> None:
        self.n_rules = n_rules
        self.n_planes = n_planes
        self.conjunction = conjunction
        self.bias = bias
        self.solver = solver
        self.alpha = alpha
        self.maxiter = maxiter
        self.popsize = popsize
        self.holdout = holdout
        self.n_refits = n_refits
        self.callback = callback
        self.random_state = random_state

    def _check_params(self) -> None:
        if int(self.n_rules) < 1 or int(self.n_planes) < 1:
            raise ValueError("n_rules and n_planes must be >= 1")
        if int(self.maxiter) < 1 or int(self.popsize) < 1:
            raise ValueError("maxiter and popsize must be >= 1")
        if not 0.0 < float(self.holdout) < 1.0:
            raise ValueError(f"holdout must be in (0, 1), got {self.holdout}")
        check_conjunction(self.conjunction)

    def _fit_model(
        self,
        Z: Array,
        T: Array,
        rng: np.random.RandomState,
        standardise: tuple[Array, Array],
        classes: tuple[object, ...],
    ) -> TSKModel:
        self._check_params()
        ridge = self._ridge()
        m, n = int(self.n_rules), Z.shape[1]
        scale, n_eff = conjunction_scale(self.conjunction, n)
        alphas = _planes(int(self.n_planes))
        weights = alphas / alphas.sum()
        xt_all = np.column_stack([np.ones(Z.shape[0]), Z]) if self.bias else Z
        perm = rng.permutation(Z.shape[0])
        n_val = round(float(self.holdout) * Z.shape[0])
        # Too little data for a split (tiny fits in estimator checks): score on the fit set.
        fit_idx, val_idx = (perm[n_val:], perm[:n_val]) if n_val >= 2 else (perm, perm)
        if fit_idx.shape[0] < 2:
            fit_idx = perm
        lo_b, hi_b = Z.min(axis=0), Z.max(axis=0)
        hi_b = np.where(hi_b > lo_b, hi_b, lo_b + 1.0)
        bounds = (
            [(float(lo_b[d]), float(hi_b[d])) for _ in range(m) for d in range(n)]
            + [(np.log(0.2), np.log(3.0))] * m
            + [(0.05, 8.0)]
        )

        def unpack(v: Array) -> tuple[Array, Array, Array]:
            means = v[: m * n].reshape(m, n)
            sigma_c = scale * np.repeat(np.exp(v[m * n : m * n + m])[:, None], n, axis=1)
            kappa = float(v[-1])
            lo, up = _plane_widths(sigma_c, np.array(kappa / (kappa + 2.0 * n_eff)), alphas)
            return means, lo, up

        def fitness(v: Array) -> float:
            means, lo, up = unpack(v)
            fir = firings_of(Z, means, lo, up)
            fit_f = [(fl[fit_idx], fu[fit_idx]) for fl, fu in fir]
            val_f = [(fl[val_idx], fu[val_idx]) for fl, fu in fir]
            q = fit_consequents(
                xt_all[fit_idx],
                T[fit_idx],
                fit_f,
                weights,
                reducer="sc",
                n_refits=0,
                alpha=ridge,
            ).consequents
            pred = predict_outputs(q, xt_all[val_idx], val_f, weights, "sc")
            return float(np.mean((pred - T[val_idx]) ** 2))

        # Seed the population around rows of the data, as the IT2 models are initialised.
        dims = len(bounds)
        pop = max(5, int(self.popsize) * dims)
        init = np.empty((pop, dims))
        for i in range(pop):
            init[i, : m * n] = random_centres(Z, m, rng).ravel()
            init[i, m * n : m * n + m] = np.log(rng.uniform(0.5, 1.5, size=m))
            init[i, -1] = rng.uniform(0.5, 4.0)
        init = np.clip(init, [b[0] for b in bounds], [b[1] for b in bounds])
        generation = [0]

        def report(intermediate_result: object) -> None:
            generation[0] += 1
            if self.callback is not None:
                self.callback(generation[0], float(getattr(intermediate_result, "fun", np.nan)))

        result = differential_evolution(
            fitness,
            bounds,
            maxiter=int(self.maxiter),
            init=init,
            rng=int(rng.randint(0, 2**31 - 1)),
            polish=False,
            tol=0.0,
            updating="deferred",
            callback=report,
        )
        means, lo, up = unpack(np.asarray(result.x, dtype=np.float64))
        fit = fit_consequents(
            xt_all,
            T,
            firings_of(Z, means, lo, up),
            weights,
            reducer="sc",
            n_refits=int(self.n_refits),
            alpha=ridge,
        )
        self.training_mse_, self.alpha_ = fit.history, fit.alpha
        q = fit.consequents
        self.fitness_ = float(result.fun)
        return TSKModel(
            standardise[0],
            standardise[1],
            classes,
            means,
            lo,
            up,
            weights,
            q,
            bool(self.bias),
            "sc",
        )
