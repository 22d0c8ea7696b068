"""Centre-of-sets type reducers for interval type-2 TSK systems, vectorised over samples.

Every reducer takes rule outputs ``y`` and firing bounds ``f_lower``, ``f_upper`` of shape
(P, M) — P samples, M rules — and returns ``(y_l, y_r)`` of shape (P,). ``y`` may also be an
interval consequent of shape (P, M, 2) holding ``[y_l^j, y_r^j]``; ``y_l`` is then reduced from
the left ends and ``y_r`` from the right ends. The crisp output is ``(y_l + y_r) / 2``.

Exact reducers (:func:`km`, :func:`ekm`, :func:`sc`) compute

    y_l = min over θ_j ∈ [f_j, f̄_j] of Σ θ_j y_l^j / Σ θ_j,   y_r = the max with y_r^j,

and agree with each other and with enumeration of all M+1 switch points to rounding.
:func:`wu_mendel` gives the closed-form uncertainty-bound approximation and :func:`nie_tan` the
closed-form Nie–Tan output.

Defined edge cases, identical in every reducer:

* **All lower firings zero, some upper > 0:** the exact answer, ``y_l = min{y_l^j : f̄_j > 0}``
  and ``y_r = max{y_r^j : f̄_j > 0}`` (Table I, step 1).
* **All firings zero:** ``y_l = min_j y_l^j`` and ``y_r = max_j y_r^j`` — the limit of the type
  reduced set as the firing intervals shrink to [0, ε]: the system knows nothing, so its output
  interval spans every rule. Gaussian rule bases never reach this after the log-domain shift
  (:mod:`rovapp.fuzzy.firing`); triangular ones can, and a controller should check
  ``f_upper.sum(axis=1) == 0`` itself if it wants a different fallback.
* **Ties:** equal rule outputs change the switch point, never the value; iterations stop when
  the switch set is unchanged, with a cap of M + 1 iterations so rounding cannot make a mask
  toggle forever.

Firings are relative: each sample is rescaled to a largest upper firing of 1, and firings below
the smallest normal float (≈ 2.2e-308) relative to that are treated as zero. Inputs are not
checked for ``0 ≤ f_lower ≤ f_upper`` (this is the on-board hot path); callers build them with
:mod:`rovapp.fuzzy.firing`.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from rovapp.fuzzy._reduce_core import (
    _edge_rows,
    _improves,
    _km_endpoint,
    _mask_weights,
    _prepare,
    _safe_div,
)

__all__ = [
    "ReducerWeights",
    "WuMendelBounds",
    "ekm",
    "km",
    "km_weights",
    "nie_tan",
    "sc",
    "sc_weights",
    "wu_mendel",
]

Array = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


class WuMendelBounds(NamedTuple):
    """Wu–Mendel inner and outer bounds: ``y_l_lower ≤ y_l ≤ y_l_upper`` and likewise y_r."""

    y_l_lower: Array
    y_l_upper: Array
    y_r_lower: Array
    y_r_upper: Array


class ReducerWeights(NamedTuple):
    """Exact endpoints with the normalised weights that produce them.

    ``y_l = Σ_j phi_l[:, j] y_l^j`` and ``y_r = Σ_j phi_r[:, j] y_r^j``; each row of the weights
    sums to 1. These are the φ of the paper's Eq. 12 (before the factor ½) used to build H.
    """

    y_l: Array
    y_r: Array
    phi_l: Array
    phi_r: Array


def _sc_endpoint(v: Array, fl: Array, fu: Array, d: Array, left: bool) -> tuple[Array, BoolArray]:
    m = v.shape[1]
    # Table I starts from the all-upper average (z_j = 1 for every rule).
    y = _safe_div(np.sum(fu * v, axis=1), np.sum(fu, axis=1))
    mask = np.ones(v.shape, dtype=bool)
    done = np.zeros(v.shape[0], dtype=bool)
    a = np.sum(fl * v, axis=1)
    b = np.sum(fl, axis=1)
    for _ in range(m + 1):
        # Rules below the current y_l keep their upper firing; for y_r, the rules above it.
        new = v < y[:, None] if left else v > y[:, None]
        changed = np.any(new != mask, axis=1) & ~done
        if not np.any(changed):
            break
        cand = _safe_div(a + np.sum(d * v * new, axis=1), b + np.sum(d * new, axis=1))
        accept = changed & _improves(cand, y, left)
        y = np.where(accept, cand, y)
        mask = np.where(accept[:, None], new, mask)
        done |= ~accept
    return y, mask


def _sc_core(y: ArrayLike, f_lower: ArrayLike, f_upper: ArrayLike) -> ReducerWeights:
    yl, yr, fl, fu = _prepare(y, f_lower, f_upper)
    d = fu - fl
    y_l, mask_l = _sc_endpoint(yl, fl, fu, d, left=True)
    y_r, mask_r = _sc_endpoint(yr, fl, fu, d, left=False)
    no_lower, use, edge_l, edge_r = _edge_rows(yl, yr, fl, fu)
    if np.any(no_lower):
        y_l = np.where(no_lower, edge_l, y_l)
        y_r = np.where(no_lower, edge_r, y_r)
        rows = no_lower[:, None]
        mask_l = np.where(rows, use & (yl <= edge_l[:, None]), mask_l)
        mask_r = np.where(rows, use & (yr >= edge_r[:, None]), mask_r)
    # Weights on the edge rows: all mass on the extreme rule(s), by upper firing (or equally
    # when nothing fires).
    base_u = np.where(np.any(fu > 0, axis=1, keepdims=True), fu, 1.0)
    fl_w = np.where(no_lower[:, None], 0.0, fl)
    d_w = np.where(no_lower[:, None], base_u, d)
    phi_l = _mask_weights(fl_w, d_w, mask_l)
    phi_r = _mask_weights(fl_w, d_w, mask_r)
    return ReducerWeights(y_l, y_r, phi_l, phi_r)


def sc(y: ArrayLike, f_lower: ArrayLike, f_upper: ArrayLike) -> tuple[Array, Array]:
    """SC (COSTRWSR-derived, sort-free) type reduction: the paper's Table I, vectorised.

    Starts every endpoint from the all-upper weighted average and moves rules on the wrong side
    of the current estimate to their lower firing, until the switch masks are stable. The
    sequence of estimates is monotone, so it stops after at most M + 1 passes, at the KM value.

    Args:
        y: rule outputs, (P, M) or interval consequents (P, M, 2).
        f_lower: lower firings, (P, M).
        f_upper: upper firings, (P, M).

    Returns:
        ``(y_l, y_r)``, each (P,).
    """
    r = _sc_core(y, f_lower, f_upper)
    return r.y_l, r.y_r


def sc_weights(y: ArrayLike, f_lower: ArrayLike, f_upper: ArrayLike) -> ReducerWeights:
    """SC endpoints together with their normalised weights (the paper's Eq. 12 terms).

    Args:
        y: rule outputs, (P, M) or (P, M, 2).
        f_lower: lower firings, (P, M).
        f_upper: upper firings, (P, M).

    Returns:
        The endpoints and weights ``phi_l``, ``phi_r`` of shape (P, M).
    """
    return _sc_core(y, f_lower, f_upper)


def _km_core(y: ArrayLike, f_lower: ArrayLike, f_upper: ArrayLike, *, enhanced: bool) -> Array:
    yl, yr, fl, fu = _prepare(y, f_lower, f_upper)
    y_l, _, _ = _km_endpoint(yl, fl, fu, True, enhanced=enhanced)
    y_r, _, _ = _km_endpoint(yr, fl, fu, False, enhanced=enhanced)
    no_lower, _, edge_l, edge_r = _edge_rows(yl, yr, fl, fu)
    return np.stack([np.where(no_lower, edge_l, y_l), np.where(no_lower, edge_r, y_r)])


def km(y: ArrayLike, f_lower: ArrayLike, f_upper: ArrayLike) -> tuple[Array, Array]:
    """Karnik–Mendel type reduction, vectorised.

    Sorts the rule outputs per sample, starts from the mid-firing average and iterates the
    switch index k (y^k ≤ y ≤ y^{k+1}) to a fixed point, with O(1) updates from cumulative sums.

    Args:
        y: rule outputs, (P, M) or interval consequents (P, M, 2).
        f_lower: lower firings, (P, M).
        f_upper: upper firings, (P, M).

    Returns:
        ``(y_l, y_r)``, each (P,).
    """
    out = _km_core(y, f_lower, f_upper, enhanced=False)
    return out[0], out[1]


def km_weights(y: ArrayLike, f_lower: ArrayLike, f_upper: ArrayLike) -> ReducerWeights:
    """KM endpoints with their normalised weights (same value as :func:`sc_weights`).

    Args:
        y: rule outputs, (P, M) or (P, M, 2).
        f_lower: lower firings, (P, M).
        f_upper: upper firings, (P, M).

    Returns:
        The endpoints and weights ``phi_l``, ``phi_r`` of shape (P, M).
    """
    yl, yr, fl, fu = _prepare(y, f_lower, f_upper)
    d = fu - fl
    ranks = np.arange(fl.shape[1])[None, :]
    out = []
    for v, left in ((yl, True), (yr, False)):
        value, k, order = _km_endpoint(v, fl, fu, left, enhanced=False)
        # Position of each rule in the sorted order; the k smallest take the upper firing for
        # y_l (the lower one for y_r).
        rank = np.empty_like(order)
        np.put_along_axis(rank, order, np.broadcast_to(ranks, order.shape), axis=1)
        low_part = rank < k[:, None]
        out.append((value, _mask_weights(fl, d, low_part if left else ~low_part)))
    (y_l, phi_l), (y_r, phi_r) = out
    no_lower, _, edge_l, edge_r = _edge_rows(yl, yr, fl, fu)
    if np.any(no_lower):
        edge = _sc_core(np.stack([yl, yr], axis=-1), fl, fu)
        rows = no_lower[:, None]
        y_l, y_r = np.where(no_lower, edge_l, y_l), np.where(no_lower, edge_r, y_r)
        phi_l, phi_r = np.where(rows, edge.phi_l, phi_l), np.where(rows, edge.phi_r, phi_r)
    return ReducerWeights(y_l, y_r, phi_l, phi_r)


def ekm(y: ArrayLike, f_lower: ArrayLike, f_upper: ArrayLike) -> tuple[Array, Array]:
    """Enhanced Karnik–Mendel type reduction (Wu & Mendel 2009), vectorised.

    Same fixed point as :func:`km`, started from k = round(M/2.4) (left) and round(M/1.7)
    (right), stopping when the integer switch index no longer changes.

    Args:
        y: rule outputs, (P, M) or interval consequents (P, M, 2).
        f_lower: lower firings, (P, M).
        f_upper: upper firings, (P, M).

    Returns:
        ``(y_l, y_r)``, each (P,).
    """
    out = _km_core(y, f_lower, f_upper, enhanced=True)
    return out[0], out[1]


def wu_mendel(
    y: ArrayLike, f_lower: ArrayLike, f_upper: ArrayLike
) -> tuple[Array, Array, WuMendelBounds]:
    """Wu–Mendel uncertainty-bound type reduction (Wu & Mendel 2002), closed form.

    No sorting or iteration: only the extreme rule outputs and weighted sums are needed, which
    makes it the reducer of the IT2 fuzzy PD controllers. The bounds bracket the exact
    endpoints, and the estimate of each endpoint is the middle of its bounds.

    Where the sum of lower firings is zero the formulas are undefined; there the exact
    endpoints (the edge case of this module) are returned as both bounds. Where all
    consequents are equal the correction term is 0/0 and is taken as 0.

    Args:
        y: rule outputs, (P, M) or interval consequents (P, M, 2).
        f_lower: lower firings, (P, M).
        f_upper: upper firings, (P, M).

    Returns:
        ``(y_l, y_r, bounds)``: the estimated endpoints, each (P,), and their bounds.
    """
    yl, yr, fl, fu = _prepare(y, f_lower, f_upper)
    sl, su = np.sum(fl, axis=1), np.sum(fu, axis=1)
    l0, lm = _safe_div(np.sum(fl * yl, axis=1), sl), _safe_div(np.sum(fu * yl, axis=1), su)
    r0, rm = _safe_div(np.sum(fu * yr, axis=1), su), _safe_div(np.sum(fl * yr, axis=1), sl)
    l_in = np.minimum(l0, lm)
    r_in = np.maximum(r0, rm)
    l1, lmax = np.min(yl, axis=1, keepdims=True), np.max(yl, axis=1, keepdims=True)
    r1, rmax = np.min(yr, axis=1, keepdims=True), np.max(yr, axis=1, keepdims=True)
    pl, ql = np.sum(fl * (yl - l1), axis=1), np.sum(fu * (lmax - yl), axis=1)
    pr, qr = np.sum(fu * (yr - r1), axis=1), np.sum(fl * (rmax - yr), axis=1)
    # The correction c·p·q/(p + q) with c = Σd / (Σf̄ Σf), regrouped so that the sums over lower
    # firings are divided by Σf first: Σf̄·Σf underflows, and 1/Σf overflows, when the FOU
    # has collapsed (f ≪ f̄), but p/Σf and q/Σf are bounded weighted averages.
    spread = _safe_div(np.sum(fu - fl, axis=1), su)
    l_out = l_in - spread * _safe_div(pl, sl) * _safe_div(ql, pl + ql)
    r_out = r_in + spread * _safe_div(qr, sl) * _safe_div(pr, pr + qr)
    no_lower, _, edge_l, edge_r = _edge_rows(yl, yr, fl, fu)
    if np.any(no_lower):
        l_out, l_in = np.where(no_lower, edge_l, l_out), np.where(no_lower, edge_l, l_in)
        r_in, r_out = np.where(no_lower, edge_r, r_in), np.where(no_lower, edge_r, r_out)
    bounds = WuMendelBounds(l_out, l_in, r_in, r_out)
    return 0.5 * (l_out + l_in), 0.5 * (r_in + r_out), bounds


def nie_tan(y: ArrayLike, f_lower: ArrayLike, f_upper: ArrayLike) -> tuple[Array, Array]:
    """Nie–Tan closed-form type reduction: weights ``f_j + f̄_j``.

    The crisp Nie–Tan output is ``Σ (f_j + f̄_j) c_j / Σ (f_j + f̄_j)`` with ``c_j`` the centre of
    rule j's consequent. Returned as ``(y_l, y_r)`` = the same weighted averages of the left and
    right consequent ends, whose midpoint is that crisp output (for crisp consequents
    ``y_l == y_r``). Samples with no firing at all get the module's ``[min, max]`` fallback.

    Args:
        y: rule outputs, (P, M) or interval consequents (P, M, 2).
        f_lower: lower firings, (P, M).
        f_upper: upper firings, (P, M).

    Returns:
        ``(y_l, y_r)``, each (P,).
    """
    yl, yr, fl, fu = _prepare(y, f_lower, f_upper)
    w = fl + fu
    s = np.sum(w, axis=1)
    out_l, out_r = _safe_div(np.sum(w * yl, axis=1), s), _safe_div(np.sum(w * yr, axis=1), s)
    dead = s <= 0
    if np.any(dead):
        out_l = np.where(dead, np.min(yl, axis=1), out_l)
        out_r = np.where(dead, np.max(yr, axis=1), out_r)
    return out_l, out_r
