"""ELM-style consequent fitting for TSK fuzzy systems (the paper's Eqs. 8–12).

With the switch points fixed, a TSK system's crisp output is linear in its consequents:
y_p = ½(y_l + y_r) = Σ_j φ̄_pj · q_j·x̃_p with φ̄ = ½(φ_l + φ_r), so Q solves H Q = T with
h_p = [φ̄_p1 x̃_p, …, φ̄_pM x̃_p] (Eq. 9). But the SC/KM switch points depend on the rule outputs,
i.e. on Q itself (notes §1.9). The recipe used here:

1. Solve Q₀ with the Nie–Tan weights φ = (f + f̄)/Σ(f + f̄), which need no switch points.
2. ``n_refits`` times: compute the SC (or KM) weights of the current Q, re-solve. With an
   automatic ridge strength each of these solves picks its own by leave-one-out error: a
   strength picked on the Nie–Tan H can be far too weak for the SC H (measured: with α = 1e-8
   from the NT solve, Q₀'s training MSE under SC was 150–960 on the 5-input sonar set).
3. Keep the iterate whose training MSE *under the inference reducer* is lowest (Q₀ included).

The refit loop is not guaranteed to converge (switch sets can oscillate), which is why it keeps
the best iterate rather than the last. ``n_refits = 0`` is "fit with NT, infer with SC".
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
import scipy.linalg
from numpy.typing import NDArray

from rovapp.classifier.models import reduce_outputs
from rovapp.fuzzy.reducers import km_weights, sc_weights

__all__ = [
    "RIDGE_GRID",
    "FitResult",
    "design_matrix",
    "fit_consequents",
    "initial_design",
    "loo_ridge",
    "predict_outputs",
    "select_ridge_alpha",
    "solve_least_squares",
]

Array = NDArray[np.float64]
Firings = Sequence[tuple[Array, Array]]


def solve_least_squares(H: Array, T: Array, alpha: float) -> Array:
    """Minimum-norm least squares ``H⁺ T`` (alpha = 0) or ridge ``(HᵀH + αI)⁻¹ HᵀT``.

    Args:
        H: design matrix, (P, K).
        T: targets, (P, C).
        alpha: ridge strength; 0 gives the Moore–Penrose solution of the paper's Eq. 11.

    Returns:
        Coefficients, (K, C).
    """
    out: Array
    if alpha <= 0:
        out = np.asarray(np.linalg.lstsq(H, T, rcond=None)[0], dtype=np.float64)
        return out
    k = H.shape[1]
    if H.shape[0] >= k:
        gram = H.T @ H
        gram[np.diag_indices(k)] += alpha
        try:
            out = scipy.linalg.solve(gram, H.T @ T, assume_a="pos")
        except (np.linalg.LinAlgError, scipy.linalg.LinAlgError):
            out = np.asarray(np.linalg.lstsq(gram, H.T @ T, rcond=None)[0], dtype=np.float64)
        return out
    # Fewer samples than columns: the dual form needs a P × P solve only.
    gram = H @ H.T
    gram[np.diag_indices(H.shape[0])] += alpha
    out = H.T @ scipy.linalg.solve(gram, T, assume_a="pos")
    return out


#: Ridge strengths tried by :func:`select_ridge_alpha` (``solver="auto"``).
RIDGE_GRID = tuple(10.0**k for k in range(-8, 2))


def loo_ridge(H: Array, T: Array, grid: Sequence[float] = RIDGE_GRID) -> tuple[float, float]:
    """Ridge strength of lowest leave-one-out squared error (PRESS) on a grid, and that error.

    For ridge regression the LOO residual of row i is r_i / (1 − h_ii), with h_ii the diagonal
    of the hat matrix U diag(s²/(s² + α)) Uᵀ, so every α on the grid costs O(P·K), not a refit.
    α = 0 (the pseudo-inverse) is allowed: directions with s = 0 then get no weight.

    Args:
        H: design matrix, (P, K).
        T: targets, (P, C).
        grid: candidate strengths (≥ 0).

    Returns:
        ``(alpha, mean LOO squared error)`` of the best α of the grid.
    """
    try:
        U, s, _ = np.linalg.svd(H, full_matrices=False)
    except np.linalg.LinAlgError:
        # LAPACK's divide-and-conquer SVD (gesdd) can fail to converge on nearly rank-deficient
        # matrices (seen on the digits set); the QR-iteration driver is slower but robust.
        U, s, _ = scipy.linalg.svd(H, full_matrices=False, lapack_driver="gesvd")
    ut = U.T @ T
    u2 = U * U
    s2 = s * s
    best, best_err = float(grid[0]), np.inf
    for alpha in grid:
        denom = s2 + alpha
        shrink = np.divide(s2, denom, out=np.zeros_like(s2), where=denom > 0)
        resid = T - U @ (shrink[:, None] * ut)
        # Rows with leverage ~1 (P ≤ K) have no LOO information; keep them finite.
        lever = np.minimum(u2 @ shrink, 1.0 - 1e-12)
        err = float(np.mean((resid / (1.0 - lever)[:, None]) ** 2))
        if err < best_err:
            best, best_err = float(alpha), err
    return best, best_err


def select_ridge_alpha(H: Array, T: Array, grid: Sequence[float] = RIDGE_GRID) -> float:
    """Ridge strength with the lowest leave-one-out squared error (see :func:`loo_ridge`).

    Args:
        H: design matrix, (P, K).
        T: targets, (P, C).
        grid: candidate strengths.

    Returns:
        The best α of the grid.
    """
    return loo_ridge(H, T, grid)[0]


class FitResult(NamedTuple):
    """Result of :func:`fit_consequents`."""

    consequents: Array  # (C, M, D)
    history: list[float]  # training MSE of every iterate, Q₀ first
    alpha: float  # ridge strength of the first solve (0 = pseudo-inverse)


def design_matrix(phi: Array, xt: Array) -> Array:
    """H of Eq. 9: row p is [φ_p1 x̃_p, …, φ_pM x̃_p], shape (P, M·D)."""
    p, m = phi.shape
    h: Array = (phi[:, :, None] * xt[:, None, :]).reshape(p, m * xt.shape[1])
    return h


def _nt_phi(firings: Firings, plane_weights: Array) -> Array:
    phi = np.zeros_like(firings[0][0])
    for weight, (fl, fu) in zip(plane_weights, firings, strict=True):
        s = fl + fu
        phi += weight * s / s.sum(axis=1, keepdims=True)
    return phi


def initial_design(xt: Array, firings: Firings, plane_weights: Array, reducer: str) -> Array:
    """H of the first solve (step 1): type-1 weights for ``"type1"``, Nie–Tan weights else."""
    if reducer == "type1":
        phi = np.zeros_like(firings[0][1])
        for weight, (_, fu) in zip(plane_weights, firings, strict=True):
            phi += weight * fu / fu.sum(axis=1, keepdims=True)
    else:
        phi = _nt_phi(firings, plane_weights)
    return design_matrix(phi, xt)


def predict_outputs(
    q: Array, xt: Array, firings: Firings, plane_weights: Array, reducer: str
) -> Array:
    """Crisp outputs (P, C) of consequents q (C, M, D) under the given firings and reducer."""
    c, m, d = q.shape
    w = (xt @ q.reshape(c * m, d).T).reshape(-1, c, m)
    out = np.zeros((xt.shape[0], c))
    for weight, (fl, fu) in zip(plane_weights, firings, strict=True):
        out += weight * reduce_outputs(w, fl, fu, reducer)
    return out


def _evaluate(
    q: Array, xt: Array, firings: Firings, plane_weights: Array, reducer: str
) -> tuple[Array, list[Array]]:
    """Predictions (P, C) under the switch-point reducer, and each output's φ̄ for the next H.

    One weights pass per plane gives both: the SC/KM endpoints and the weights that make them.
    """
    c, m, d = q.shape
    w = (xt @ q.reshape(c * m, d).T).reshape(-1, c, m)
    fn = km_weights if reducer == "km" else sc_weights
    pred = np.zeros((xt.shape[0], c))
    phis = [np.zeros((xt.shape[0], m)) for _ in range(c)]
    for weight, (fl, fu) in zip(plane_weights, firings, strict=True):
        for k in range(c):
            r = fn(w[:, k, :], fl, fu)
            pred[:, k] += weight * 0.5 * (r.y_l + r.y_r)
            phis[k] += weight * 0.5 * (r.phi_l + r.phi_r)
    return pred, phis


def fit_consequents(
    xt: Array,
    T: Array,
    firings: Firings,
    plane_weights: Array,
    *,
    reducer: str,
    n_refits: int,
    alpha: float | None,
) -> FitResult:
    """Fit the consequents of a TSK system by the recipe of this module.

    Args:
        xt: regressors x̃, (P, D).
        T: targets, (P, C).
        firings: (f_lower, f_upper) per α-plane, each (P, M).
        plane_weights: weight per α-plane, (K,), summing to 1.
        reducer: inference reducer: ``"sc"``, ``"km"``, ``"nie_tan"`` or ``"type1"``.
        n_refits: refits with the reducer's own switch points (ignored for the closed-form
            reducers, whose H does not depend on the consequents).
        alpha: ridge strength (0 = pseudo-inverse; None = chosen by leave-one-out error on
            every design matrix solved: the first one and each refit's, per output).

    Returns:
        The consequents (C, M, D), the training MSE of every iterate (Q₀ first) and the α of
        the first solve.
    """
    d = xt.shape[1]
    m = firings[0][0].shape[1]
    c = T.shape[1]
    h0 = initial_design(xt, firings, plane_weights, reducer)
    reselect = alpha is None
    if alpha is None:
        alpha = select_ridge_alpha(h0, T)
    q = solve_least_squares(h0, T, alpha).T.reshape(c, m, d)
    if reducer not in ("sc", "km") or n_refits == 0:
        pred = predict_outputs(q, xt, firings, plane_weights, reducer)
        return FitResult(q, [float(np.mean((pred - T) ** 2))], alpha)
    pred, phis = _evaluate(q, xt, firings, plane_weights, reducer)
    history = [float(np.mean((pred - T) ** 2))]
    best_q, best = q, history[0]
    for _ in range(n_refits):
        # Each output has its own switch points, hence its own H.
        hs = [design_matrix(phis[k], xt) for k in range(c)]
        alphas = [
            select_ridge_alpha(h, T[:, k : k + 1]) if reselect else alpha for k, h in enumerate(hs)
        ]
        q = np.stack(
            [
                solve_least_squares(h, T[:, k : k + 1], a)[:, 0].reshape(m, d)
                for k, (h, a) in enumerate(zip(hs, alphas, strict=True))
            ]
        )
        pred, phis = _evaluate(q, xt, firings, plane_weights, reducer)
        history.append(float(np.mean((pred - T) ** 2)))
        if history[-1] < best:
            best_q, best = q, history[-1]
    return FitResult(best_q, history, alpha)
