"""Trained models as plain numpy data: the inference path, with no scikit-learn involved.

The estimators in :mod:`rovapp.classifier` train; what they learn is one of these frozen
dataclasses, which is what model files hold and what the vehicle runs. Two kinds:

* :class:`TSKModel` — a TSK fuzzy system (type-1, interval type-2 or general type-2 by
  α-planes) with Gaussian antecedents and linear consequents;
* :class:`ELMModel` — a single-hidden-layer sigmoid network.

Both standardise the inputs with the training mean and scale, and produce one output per class
(a single output for two classes: positive means ``classes[1]``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from numpy.typing import ArrayLike, NDArray

from rovapp.classifier.single import SingleSampleTSK
from rovapp.fuzzy.firing import shifted_exp
from rovapp.fuzzy.reducers import km, nie_tan, sc

__all__ = ["REDUCERS", "ELMModel", "TSKModel", "probabilities"]

Array = NDArray[np.float64]

#: Type reducers a :class:`TSKModel` can run at inference.
REDUCERS = ("sc", "km", "nie_tan", "type1")


def probabilities(scores: Array) -> Array:
    """Class probabilities from raw outputs.

    Two classes (scores of shape (P,), targets ±1): ``p1 = 1 / (1 + exp(-2 s))``, so s = ±1 maps
    to 0.88 / 0.12. More classes ((P, C), one-vs-rest ±1 targets): a softmax of ``2 s``. Both
    are monotone in the scores, as scikit-learn requires.
    """
    if scores.ndim == 1:
        p1 = 0.5 * (1.0 + np.tanh(scores))  # = 1/(1+exp(-2s)), without overflow
        return np.column_stack([1.0 - p1, p1])
    z = 2.0 * (scores - scores.max(axis=1, keepdims=True))
    e = np.exp(z)
    out: Array = e / e.sum(axis=1, keepdims=True)
    return out


@dataclass(frozen=True)
class _Standardised:
    x_mean: Array
    x_scale: Array
    classes: tuple[object, ...]

    @property
    def n_features(self) -> int:
        """Number of input features."""
        return int(self.x_mean.shape[0])

    def _inputs(self, X: ArrayLike) -> Array:
        x = np.asarray(X, dtype=np.float64)
        if x.ndim == 1:
            x = x[None, :]
        if x.ndim != 2 or x.shape[1] != self.n_features:
            raise ValueError(f"expected inputs of shape (P, {self.n_features}), got {x.shape}")
        z: Array = (x - self.x_mean) / self.x_scale
        return z

    def decision_function(self, X: ArrayLike) -> Array:  # pragma: no cover - abstract
        """Raw outputs: (P,) for two classes, (P, C) otherwise."""
        raise NotImplementedError

    def predict_proba(self, X: ArrayLike) -> Array:
        """Class probabilities, (P, C); column j is ``classes[j]``."""
        return probabilities(self.decision_function(X))

    def predict(self, X: ArrayLike) -> NDArray[np.object_]:
        """Predicted class labels, (P,)."""
        scores = self.decision_function(X)
        idx = (scores > 0).astype(np.intp) if scores.ndim == 1 else np.argmax(scores, axis=1)
        labels: NDArray[np.object_] = np.asarray(self.classes, dtype=object)[idx]
        return labels


@dataclass(frozen=True)
class TSKModel(_Standardised):
    """A TSK fuzzy classifier with Gaussian antecedents and linear consequents.

    Rule j of output c: IF x_1 is Ã_j1 AND … THEN w_cj = q_cj · x̃ with x̃ = [1, z] (``bias``) or
    z, z the standardised input. Each of the K α-planes k holds the rule base's width intervals
    [σ_lower[k], σ_upper[k]]; a type-1 system has K = 1 and σ_lower = σ_upper, an interval type-2
    system K = 1, a general type-2 system several planes. The output is
    Σ_k plane_weights[k] · (y_l(k) + y_r(k)) / 2, each plane reduced with ``reducer``.

    Attributes:
        means: rule centres in standardised units, (M, N).
        sigma_lower: lower-MF widths per plane, (K, M, N).
        sigma_upper: upper-MF widths per plane, (K, M, N).
        plane_weights: weight of each α-plane, (K,), summing to 1.
        consequents: q, (C_out, M, D) with D = N + 1 if ``bias`` else N; C_out = 1 for two
            classes.
        bias: whether the consequents have a constant term.
        reducer: ``"sc"``, ``"km"``, ``"nie_tan"`` or ``"type1"`` (plain weighted average of the
            upper firings).
    """

    means: Array
    sigma_lower: Array
    sigma_upper: Array
    plane_weights: Array
    consequents: Array
    bias: bool
    reducer: str

    def __post_init__(self) -> None:
        m, n = self.means.shape
        k = self.plane_weights.shape[0]
        d = n + 1 if self.bias else n
        if self.sigma_lower.shape != (k, m, n) or self.sigma_upper.shape != (k, m, n):
            raise ValueError(f"width arrays must be ({k}, {m}, {n})")
        if self.consequents.ndim != 3 or self.consequents.shape[1:] != (m, d):
            raise ValueError(f"consequents must be (C, {m}, {d}), got {self.consequents.shape}")
        if self.x_mean.shape != (n,) or self.x_scale.shape != (n,):
            raise ValueError(f"standardisation arrays must be ({n},)")
        if self.reducer not in REDUCERS:
            raise ValueError(f"unknown reducer {self.reducer!r}; expected one of {REDUCERS}")
        if not (np.all(self.sigma_lower > 0) and np.all(self.sigma_upper >= self.sigma_lower)):
            raise ValueError("widths must satisfy 0 < sigma_lower <= sigma_upper")

    def _one_row(self, x: Array) -> list[float] | None:
        # The fast path only for one finite row; anything else goes through the checked path.
        if x.shape != (1, self.n_features):
            return None
        row: list[float] = x[0].tolist()
        return row if all(math.isfinite(v) for v in row) else None

    def predict_proba(self, X: ArrayLike) -> Array:
        """Class probabilities, (P, C); column j is ``classes[j]``."""
        x = np.asarray(X, dtype=np.float64)
        row = self._one_row(x)
        if row is not None:
            return np.array([self.single.proba(row)])
        return probabilities(self.decision_function(x))

    @property
    def n_rules(self) -> int:
        """Number of rules M."""
        return int(self.means.shape[0])

    def regressors(self, z: Array) -> Array:
        """x̃ for standardised inputs z, (P, D)."""
        return np.column_stack([np.ones(z.shape[0]), z]) if self.bias else z

    def plane_firings(self, z: Array) -> list[tuple[Array, Array]]:
        """Shifted (f_lower, f_upper) of every α-plane, each (P, M)."""
        out = []
        for s_lo, s_up in zip(self.sigma_lower, self.sigma_upper, strict=True):
            # Broadcasting (P, 1, N) against (M, N): tiny for the paper's sizes and exactly
            # per-sample, which batch-independent predictions need.
            diff = z[:, None, :] - self.means
            log_lo = -0.5 * np.sum((diff / s_lo) ** 2, axis=2)
            log_up = -0.5 * np.sum((diff / s_up) ** 2, axis=2)
            out.append(shifted_exp(log_lo, log_up))
        return out

    def rule_outputs(self, xt: Array) -> Array:
        """Rule outputs w, (P, C_out, M)."""
        c, m, d = self.consequents.shape
        w: Array = (xt @ self.consequents.reshape(c * m, d).T).reshape(-1, c, m)
        return w

    @cached_property
    def single(self) -> SingleSampleTSK:
        """The same model as Python lists, for fast one-sample inference."""
        return SingleSampleTSK(
            self.x_mean.tolist(),
            self.x_scale.tolist(),
            self.means.tolist(),
            (1.0 / self.sigma_lower).tolist(),
            (1.0 / self.sigma_upper).tolist(),
            self.plane_weights.tolist(),
            self.consequents.tolist(),
            self.bias,
            self.reducer,
        )

    def decision_function(self, X: ArrayLike) -> Array:
        """Raw outputs: (P,) for two classes (positive = ``classes[1]``), (P, C) otherwise.

        A single sample takes the pure-Python path (:mod:`rovapp.classifier.single`), which
        agrees with the batch path to rounding and is several times faster on board.
        """
        x = np.asarray(X, dtype=np.float64)
        row = self._one_row(x)
        if row is not None:
            out1 = np.array([self.single.decision(row)])
            return out1[:, 0] if out1.shape[1] == 1 else out1
        z = self._inputs(x)
        w = self.rule_outputs(self.regressors(z))
        p, c, _ = w.shape
        out = np.zeros((p, c))
        for weight, (f_lo, f_up) in zip(self.plane_weights, self.plane_firings(z), strict=True):
            out += weight * reduce_outputs(w, f_lo, f_up, self.reducer)
        return out[:, 0] if c == 1 else out


def reduce_outputs(w: Array, f_lower: Array, f_upper: Array, reducer: str) -> Array:
    """Crisp outputs (y_l + y_r)/2 of rule outputs w (P, C, M) under one firing interval (P, M).

    Returns:
        (P, C).
    """
    p, c, m = w.shape
    if reducer == "type1":
        t1: Array = np.einsum("pcm,pm->pc", w, f_upper / f_upper.sum(axis=1, keepdims=True))
        return t1
    # Every output channel shares the firings but has its own switch points.
    flat = w.reshape(p * c, m)
    fl = np.repeat(f_lower, c, axis=0)
    fu = np.repeat(f_upper, c, axis=0)
    fn = {"sc": sc, "km": km, "nie_tan": nie_tan}[reducer]
    y_l, y_r = fn(flat, fl, fu)
    out: Array = (0.5 * (y_l + y_r)).reshape(p, c)
    return out


@dataclass(frozen=True)
class ELMModel(_Standardised):
    """Extreme learning machine: sigmoid hidden layer, linear output.

    Attributes:
        input_weights: W, (N, L).
        hidden_bias: b, (L,).
        output_weights: β, (L, C_out); C_out = 1 for two classes.
    """

    input_weights: Array
    hidden_bias: Array
    output_weights: Array

    def __post_init__(self) -> None:
        n, h = self.input_weights.shape
        if self.hidden_bias.shape != (h,) or self.output_weights.ndim != 2:
            raise ValueError("hidden_bias must be (L,) and output_weights (L, C)")
        if self.output_weights.shape[0] != h or self.x_mean.shape != (n,):
            raise ValueError("ELM array shapes are inconsistent")

    def hidden(self, z: Array) -> Array:
        """Hidden-layer activations, (P, L)."""
        # tanh form of the logistic sigmoid: no overflow warning for large |a|.
        h: Array = 0.5 * (1.0 + np.tanh(0.5 * (z @ self.input_weights + self.hidden_bias)))
        return h

    def decision_function(self, X: ArrayLike) -> Array:
        """Raw outputs: (P,) for two classes (positive = ``classes[1]``), (P, C) otherwise."""
        out: Array = self.hidden(self._inputs(X)) @ self.output_weights
        return out[:, 0] if out.shape[1] == 1 else out
