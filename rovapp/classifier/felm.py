"""Fuzzy ELMs: type-1 FELM, FIT2-FELM (SC reduction) and IT2-FELM-KM (KM reduction).

All three draw Gaussian antecedents at random (Step 1 of the paper) — centres from training
rows, base widths σ1 = width · U(0.5, 1.5) in standardised units — and solve the linear
consequents by least squares (Step 2, Eqs. 8–11). Two things keep this working with tens of
inputs (``docs/classifier.md``):

* the default conjunction is the geometric mean of a rule's N grades (``"mean"``), run as the
  product with widths × sqrt(N): the log firing is an average, O(1) whatever N, so several
  rules share each sample instead of the nearest centre taking all the firing;
* the IT2 variants widen the upper MF to σ2 = σ1 · sqrt(1 + fou / N_eff), N_eff = 1 for the
  mean and N for the product, so that log f̄ − log f stays O(fou) whatever N (with a fixed
  ratio and the product, the lower firing of a 60-input rule is ~1e-16 of the upper one and
  the IT2 system degenerates, notes §0.4).

Training recipe for the SC/KM switch points: see :mod:`rovapp.classifier.training` (Nie–Tan
solve, then ``n_refits`` refits with the inference reducer's own weights, keeping the iterate
with the lowest training MSE under that reducer).
"""

from __future__ import annotations

import math
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from rovapp.classifier.base import (
    BaseClassifier,
    check_conjunction,
    conjunction_scale,
    random_centres,
)
from rovapp.classifier.models import TSKModel
from rovapp.classifier.training import fit_consequents
from rovapp.fuzzy.firing import shifted_exp

__all__ = ["FELMClassifier", "FIT2FELMClassifier", "IT2FELMKMClassifier", "firings_of"]

Array = NDArray[np.float64]


def firings_of(
    Z: Array, means: Array, sigma_lower: Array, sigma_upper: Array
) -> list[tuple[Array, Array]]:
    """Shifted firing intervals of every α-plane ((K, M, N) widths) for standardised Z."""
    diff = Z[:, None, :] - means
    out = []
    for s_lo, s_up in zip(sigma_lower, sigma_upper, strict=True):
        out.append(
            shifted_exp(
                -0.5 * np.sum((diff / s_lo) ** 2, axis=2), -0.5 * np.sum((diff / s_up) ** 2, axis=2)
            )
        )
    return out


class _FuzzyELM(BaseClassifier):
    _reducer: ClassVar[str] = "sc"
    _type2: ClassVar[bool] = True
    PAPER_PARAMS: ClassVar[dict[str, Any]] = {
        "width": 1.0,
        "conjunction": "product",
        "solver": "pinv",
    }

    def __init__(
        self,
        n_rules: int = 6,
        width: float = 0.7,
        fou: float = 2.0,
        conjunction: str = "mean",
        bias: bool = True,
        solver: str = "auto",
        alpha: float = 1e-6,
        n_refits: int = 3,
        random_state: int | np.random.RandomState | None = None,
    ) -> None:
        self.n_rules = n_rules
        self.width = width
        self.fou = fou
        self.conjunction = conjunction
        self.bias = bias
        self.solver = solver
        self.alpha = alpha
        self.n_refits = n_refits
        self.random_state = random_state

    def _check_params(self) -> None:
        if int(self.n_rules) < 1:
            raise ValueError(f"n_rules must be >= 1, got {self.n_rules}")
        if not float(self.width) > 0:
            raise ValueError(f"width must be > 0, got {self.width}")
        if not float(self.fou) >= 0:
            raise ValueError(f"fou must be >= 0, got {self.fou}")
        if int(self.n_refits) < 0:
            raise ValueError(f"n_refits must be >= 0, got {self.n_refits}")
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
        alpha = self._ridge()
        m, n = int(self.n_rules), Z.shape[1]
        means = random_centres(Z, m, rng)
        scale, n_eff = conjunction_scale(self.conjunction, n)
        shape = rng.uniform(0.5, 1.5, size=(m, n))
        ratio = math.sqrt(1.0 + float(self.fou) / n_eff) if self._type2 else 1.0
        weights = np.ones(1)
        xt = np.column_stack([np.ones(Z.shape[0]), Z]) if self.bias else Z
        reducer = self._reducer if self._type2 else "type1"
        s1 = float(self.width) * scale * shape
        lo, up = s1[None], (s1 * ratio)[None]
        fit = fit_consequents(
            xt,
            T,
            firings_of(Z, means, lo, up),
            weights,
            reducer=reducer,
            n_refits=int(self.n_refits),
            alpha=alpha,
        )
        self.training_mse_, self.alpha_ = fit.history, fit.alpha
        q = fit.consequents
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
            reducer,
        )


class FIT2FELMClassifier(_FuzzyELM):
    """FIT2-FELM: TSK interval type-2 fuzzy system with SC type reduction (the paper's model).

    Rules: IF x_1 is Ã_j1 AND … THEN w_j = q_j·x̃, Ã Gaussian with fixed mean and uncertain
    width [σ1, σ2]; firing in the log domain; SC (Table I) reduction; output ½(y_l + y_r).

    Two recipes (``docs/classifier.md`` has the measurements behind both):

    * the defaults — geometric-mean conjunction, width 0.7, ridge consequents with the strength
      of lowest leave-one-out error (``solver="auto"``): they work from 4 to 64 inputs;
    * the paper's — ``FIT2FELMClassifier.recipe("paper")``, i.e. ``PAPER_PARAMS`` = product
      t-norm, width 1, pseudo-inverse H⁺T (Eq. 11). Fine on the 5-range sonar set (it trained
      the shipped contour model); near chance on 60-input data, where a product of 60 grades
      makes one rule take all the firing and H⁺T overfits.

    Training recipe (the switch points depend on the consequents, notes §1.9): solve with the
    Nie–Tan weights, then ``n_refits`` refits with the SC weights of the current consequents,
    keeping the iterate with the lowest training MSE under SC. ``training_mse_`` records the
    MSE of every iterate.

    Args:
        n_rules: number of rules M (the paper uses 6).
        width: base width scale; σ1 = width · U(0.5, 1.5) in standardised units (× sqrt(N)
            with ``conjunction="mean"``).
        fou: κ in σ2 = σ1 · sqrt(1 + κ/N_eff): width uncertainty that does not collapse with
            N (N_eff = N for the product, 1 for the mean, whose log firing is an average).
        conjunction: ``"mean"`` (geometric mean of the N grades, i.e. the mean of their logs)
            or ``"product"`` (the paper's product t-norm).
        bias: consequents with a constant term (x̃ = [1, x]); the paper's rules have none.
        solver: ``"auto"`` (ridge with the strength of lowest leave-one-out error on a
            1e-8…10 grid, re-chosen for every solve of the refits), ``"pinv"`` (H⁺T, the
            paper's) or ``"ridge"`` (strength ``alpha``).
        alpha: ridge strength for ``solver="ridge"``.
        n_refits: switch-point refits after the Nie–Tan solve (0 = none).
        random_state: seed or RandomState for the random antecedents.
    """

    _reducer = "sc"


class IT2FELMKMClassifier(_FuzzyELM):
    """IT2-FELM-KM: the FIT2-FELM model with Karnik–Mendel instead of SC type reduction.

    KM and SC reach the same fixed point, so both models predict the same; the difference is
    cost (KM sorts). Parameters as :class:`FIT2FELMClassifier`.
    """

    _reducer = "km"


class FELMClassifier(_FuzzyELM):
    """Type-1 fuzzy ELM (Rong et al. 2009): Gaussian rules of width σ1, normalised firing ⊗ x̃.

    Parameters as :class:`FIT2FELMClassifier`; ``fou`` and ``n_refits`` have no effect.
    """

    _type2 = False
