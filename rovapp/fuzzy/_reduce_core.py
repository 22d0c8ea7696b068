"""Shared machinery of :mod:`rovapp.fuzzy.reducers`: input normalisation, edge cases, KM core.

Private: the public entry points and their documented semantics live in ``reducers``.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__: list[str] = []

Array = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
_TINY = float(np.finfo(np.float64).tiny)


def _prepare(y: ArrayLike, f_lower: ArrayLike, f_upper: ArrayLike) -> tuple[Array, ...]:
    fl = np.asarray(f_lower, dtype=np.float64)
    fu = np.asarray(f_upper, dtype=np.float64)
    yv = np.asarray(y, dtype=np.float64)
    if fl.ndim != 2 or fl.shape != fu.shape:
        raise ValueError(f"f_lower and f_upper must both be (P, M), got {fl.shape}, {fu.shape}")
    # Every reducer is scale-invariant per sample, so normalise each row to a largest upper
    # firing of 1 and flush what is left below the smallest normal float to zero: subnormal
    # firings carry only a few significant bits, and products like f·y round to garbage.
    top = np.max(fu, axis=1, keepdims=True)
    top = np.where(top > 0, top, 1.0)
    fl, fu = fl / top, fu / top
    fl = np.where(fl < _TINY, 0.0, fl)
    fu = np.where(fu < _TINY, 0.0, fu)
    if yv.shape == fl.shape:
        return yv, yv, fl, fu
    if yv.shape == (*fl.shape, 2):
        return yv[..., 0], yv[..., 1], fl, fu
    raise ValueError(f"y must be (P, M) or (P, M, 2) with (P, M) = {fl.shape}, got {yv.shape}")


def _safe_div(num: Array, den: Array) -> Array:
    # Rows with a zero denominator are overwritten by the edge-case rules; keep them finite and
    # warning-free here.
    ok = den > 0
    return np.where(ok, num, 0.0) / np.where(ok, den, 1.0)


def _edge_rows(
    yl: Array, yr: Array, fl: Array, fu: Array
) -> tuple[BoolArray, BoolArray, Array, Array]:
    """Rows with no lower firing, and their exact endpoints (Table I, step 1)."""
    no_lower = ~np.any(fl > 0, axis=1)
    active = fu > 0
    none_active = ~np.any(active, axis=1, keepdims=True)
    # With no rule firing at all, every rule counts (the [min, max] fallback).
    use = active | none_active
    edge_l = np.min(np.where(use, yl, np.inf), axis=1)
    edge_r = np.max(np.where(use, yr, -np.inf), axis=1)
    return no_lower, use, edge_l, edge_r


def _mask_weights(f: Array, d: Array, mask: BoolArray) -> Array:
    w = f + d * mask
    return _safe_div(w, np.sum(w, axis=1, keepdims=True))


def _improves(candidate: Array, y: Array, left: bool) -> BoolArray:
    # Every exact reducer here is monotone (y_l never rises, y_r never falls: each step is a
    # Dinkelbach/Newton step on a concave function). A step against that direction can only be
    # rounding — a rule whose output equals the estimate to the last bit when firings differ by
    # 300 orders of magnitude — so it is rejected and the row is finished.
    return candidate <= y if left else candidate >= y


class _Cums(NamedTuple):
    # Prefix sums over the k smallest rules and suffix sums over the rest, k = 0..M, of the
    # upper (u) and lower (l) firings and firing-weighted outputs (…y). Suffixes are summed
    # directly, not as total − prefix: when f_lower ≪ f_upper (a collapsed FOU) the
    # subtraction would cancel the lower-firing terms away.
    order: NDArray[np.intp]
    vs: Array
    uy_pre: Array
    u_pre: Array
    ly_pre: Array
    l_pre: Array
    uy_suf: Array
    u_suf: Array
    ly_suf: Array
    l_suf: Array


def _sorted_cumsums(v: Array, fl: Array, fu: Array) -> _Cums:
    order = np.argsort(v, axis=1, kind="stable")
    vs = np.take_along_axis(v, order, axis=1)
    ls = np.take_along_axis(fl, order, axis=1)
    us = np.take_along_axis(fu, order, axis=1)
    pad = np.zeros((v.shape[0], 1))

    def pre(a: Array) -> Array:
        return np.concatenate([pad, np.cumsum(a, axis=1)], axis=1)

    def suf(a: Array) -> Array:
        return np.concatenate([np.cumsum(a[:, ::-1], axis=1)[:, ::-1], pad], axis=1)

    uy, ly = us * vs, ls * vs
    return _Cums(order, vs, pre(uy), pre(us), pre(ly), pre(ls), suf(uy), suf(us), suf(ly), suf(ls))


def _switch_value(c: _Cums, k: NDArray[np.intp], left: bool) -> Array:
    kk = k[:, None]

    def at(a: Array) -> Array:
        return np.take_along_axis(a, kk, axis=1)[:, 0]

    if left:  # rules 1..k at upper firing, the rest at lower
        return _safe_div(at(c.uy_pre) + at(c.ly_suf), at(c.u_pre) + at(c.l_suf))
    # rules 1..k at lower firing, the rest at upper
    return _safe_div(at(c.ly_pre) + at(c.uy_suf), at(c.l_pre) + at(c.u_suf))


def _switch_index(vs: Array, y: Array, m: int) -> NDArray[np.intp]:
    # Karnik–Mendel's k with y^k ≤ y ≤ y^{k+1}, clamped to 1..M−1 as in the original: rounding
    # can put y an ulp outside [y^1, y^M], and ties at the ends do not change the value.
    k: NDArray[np.intp] = np.clip(np.sum(vs <= y[:, None], axis=1), 1, max(m - 1, 1))
    return k


def _km_endpoint(
    v: Array, fl: Array, fu: Array, left: bool, *, enhanced: bool
) -> tuple[Array, NDArray[np.intp], NDArray[np.intp]]:
    m = v.shape[1]
    cums = _sorted_cumsums(v, fl, fu)
    vs = cums.vs
    if enhanced:
        # Wu & Mendel (2009) start: k = round(M/2.4) for y_l and round(M/1.7) for y_r.
        k0 = round(m / 2.4) if left else round(m / 1.7)
        k = np.full(v.shape[0], min(max(k0, 1), max(m - 1, 1)), dtype=np.intp)
        y = _switch_value(cums, k, left)
    else:
        theta = 0.5 * (fl + fu)
        y = _safe_div(np.sum(theta * v, axis=1), np.sum(theta, axis=1))
        k = np.full(v.shape[0], -1, dtype=np.intp)
    done = np.zeros(v.shape[0], dtype=bool)
    for _ in range(m + 1):
        new = _switch_index(vs, y, m)
        changed = (new != k) & ~done
        if not np.any(changed):
            break
        cand = _switch_value(cums, new, left)
        accept = changed & _improves(cand, y, left)
        y = np.where(accept, cand, y)
        k = np.where(accept, new, k)
        done |= ~accept
    return y, k, cums.order
