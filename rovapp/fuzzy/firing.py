"""Rule firing intervals with the product t-norm, computed in the log domain.

A rule's firing is the product of its N membership grades. With tens of inputs that product
underflows to 0 and every reducer then divides 0 by 0. Summing log grades instead, and
subtracting each sample's largest log upper firing before exponentiating, keeps the strongest
rule of every sample at upper firing 1. Every type reducer in :mod:`rovapp.fuzzy.reducers` is
invariant to scaling all firings of a sample by one positive constant, so the shift changes no
output.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from rovapp.fuzzy.sets import IT2Gaussian

__all__ = ["gaussian_firing_intervals", "product_firing", "shifted_exp"]

Array = NDArray[np.float64]


def shifted_exp(log_lower: Array, log_upper: Array) -> tuple[Array, Array]:
    """Exponentiate log firings of shape (P, M) after a per-sample shift.

    Args:
        log_lower: log lower firings (may hold -inf for zero firing).
        log_upper: log upper firings, ≥ ``log_lower``.

    Returns:
        ``(f_lower, f_upper)``, each (P, M), scaled so that each sample's largest upper firing
        is 1. A sample whose upper firings are all zero stays all zero.
    """
    shift = np.max(log_upper, axis=-1, keepdims=True)
    # A sample with no firing rule has shift -inf; leave it at zero instead of making NaN.
    shift = np.where(np.isfinite(shift), shift, 0.0)
    return np.exp(log_lower - shift), np.exp(log_upper - shift)


def gaussian_firing_intervals(sets: IT2Gaussian, X: ArrayLike) -> tuple[Array, Array]:
    """Product-t-norm firing intervals of a Gaussian IT2 rule base.

    Args:
        sets: rule antecedents, parameters of shape (M, N): M rules over N inputs.
        X: inputs, shape (P, N).

    Returns:
        ``(f_lower, f_upper)``, each (P, M), shifted per sample as in :func:`shifted_exp`.

    Raises:
        ValueError: X is not (P, N) with N matching the rule base.
    """
    x = np.asarray(X, dtype=np.float64)
    if x.ndim != 2 or sets.mean.ndim != 2 or x.shape[1] != sets.mean.shape[1]:
        raise ValueError(f"X must be (P, {sets.mean.shape[-1]}), got {x.shape}")
    # Σ_d (x_d − m_jd)²/σ_jd² as a quadratic form: x²·w − 2x·(m w) + Σ m² w with w = 1/σ², one
    # matrix product per bound instead of a (P, M, N) temporary.
    x2 = x * x
    logs = []
    for sigma in (sets.sigma_lower, sets.sigma_upper):
        w = 1.0 / (sigma * sigma)
        quad = x2 @ w.T - 2.0 * (x @ (sets.mean * w).T) + np.sum(sets.mean**2 * w, axis=1)
        logs.append(-0.5 * np.maximum(quad, 0.0))
    return shifted_exp(logs[0], logs[1])


def product_firing(mu_lower: ArrayLike, mu_upper: ArrayLike) -> tuple[Array, Array]:
    """Product-t-norm firing intervals from membership grades of shape (P, M, N).

    Use this for non-Gaussian sets (e.g. the triangular sets of a controller): the grades of
    the N antecedents of each of M rules are multiplied in the log domain.

    Args:
        mu_lower: lower grades, (P, M, N), in [0, 1].
        mu_upper: upper grades, (P, M, N), ≥ ``mu_lower``.

    Returns:
        ``(f_lower, f_upper)``, each (P, M), shifted per sample as in :func:`shifted_exp`.
    """
    lo = np.asarray(mu_lower, dtype=np.float64)
    up = np.asarray(mu_upper, dtype=np.float64)
    # Zero grades are legitimate (triangles have finite support): log 0 = -inf is what we want.
    with np.errstate(divide="ignore"):
        return shifted_exp(np.sum(np.log(lo), axis=-1), np.sum(np.log(up), axis=-1))
