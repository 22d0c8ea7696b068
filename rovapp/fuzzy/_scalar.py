"""Scalar fast path of the IT2 fuzzy PD inference: one sample, three sets per input, nine rules.

The vectorised path (:meth:`IT2Triangular.membership`, ``np.outer``, :func:`wu_mendel`) costs
~200 µs per update in numpy call overhead for nine numbers; the control loop runs three of them
every cycle. This module does the same arithmetic on Python floats, *in the same order*, so
the result is bit-identical to the vectorised path:

* numpy sums a contiguous row of 9 with its pairwise kernel: eight accumulators combined as
  ``((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))``, then the ninth element added;
* ``np.clip``/``np.minimum``/``np.maximum`` pick with ``a > b ? a : b`` style comparisons,
  reproduced below so that signed zeros come out the same;
* rows with no lower firing (an edge case of the reducer) are handed to the numpy reducer.

Private: :class:`rovapp.fuzzy.controllers.IT2FuzzyPD` is the public entry point, and the tests
compare both paths bit for bit.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np
from numpy.typing import NDArray

from rovapp.fuzzy.sets import IT2Triangular

__all__: list[str] = []

_TINY = float(np.finfo(np.float64).tiny)
_NEG_INF = -math.inf

Fallback = Callable[[float, float], float]


def _sum9(v: Sequence[float]) -> float:
    # numpy's pairwise summation of a contiguous row of 9 (see the module docstring).
    return ((v[0] + v[1]) + (v[2] + v[3])) + ((v[4] + v[5]) + (v[6] + v[7])) + v[8]


def _div(num: float, den: float) -> float:
    # rovapp.fuzzy._reduce_core._safe_div on scalars.
    return num / den if den > 0 else 0.0


def _rising(x: float, a: float, b: float) -> float:
    # rovapp.fuzzy.membership._rising on scalars (the shoulder test wins, as in np.where).
    if a == _NEG_INF:
        return 1.0
    width = b - a
    if math.isfinite(width) and width > 0:
        v = x - a
        v = v if v > 0.0 else 0.0
        v = v if v < width else width
        return v / width
    return 1.0 if x >= b else 0.0


def _triangle(x: float, a: float, b: float, c: float) -> float:
    left = _rising(x, a, b)
    right = _rising(-x, -c, -b)
    return left if left < right else right


class ScalarIT2PD:
    """Membership, firing and Wu–Mendel reduction of one (E, ΔE) sample on floats.

    Args:
        sets: the three IT2 triangles N, Z, P of the controller's partition (shape (3,)).
        consequents: the nine rule outputs, row-major (E, ΔE), shape (1, 9).
        fallback: the vectorised inference ``(E, ΔE) -> U``, for the no-lower-firing edge case.
    """

    def __init__(
        self, sets: IT2Triangular, consequents: NDArray[np.float64], fallback: Fallback
    ) -> None:
        self._upper = [
            (float(sets.a[i]), float(sets.b[i]), float(sets.c[i])) for i in range(sets.b.shape[0])
        ]
        self._lower = [
            (float(sets.lower_a[i]), float(sets.b[i]), float(sets.lower_c[i]))
            for i in range(sets.b.shape[0])
        ]
        self._height = [float(h) for h in sets.lower_height]
        y = np.asarray(consequents, dtype=np.float64).reshape(1, 9)
        self._y = [float(v) for v in y[0]]
        # Constant per controller: computed once, with numpy, exactly as the reducer does.
        lo, hi = np.min(y, axis=1, keepdims=True), np.max(y, axis=1, keepdims=True)
        self._y_minus_min = [float(v) for v in (y - lo)[0]]
        self._max_minus_y = [float(v) for v in (hi - y)[0]]
        self._fallback = fallback

    def _grades(self, x: float) -> tuple[list[float], list[float]]:
        upper = [_triangle(x, a, b, c) for a, b, c in self._upper]
        lower = [
            h * _triangle(x, a, b, c)
            for h, (a, b, c) in zip(self._height, self._lower, strict=True)
        ]
        return lower, upper

    def infer(self, e_scaled: float, de_scaled: float) -> float:
        """Crisp rule output U(E, ΔE): midpoint of the Wu–Mendel endpoint estimates."""
        lo_e, up_e = self._grades(e_scaled)
        lo_d, up_d = self._grades(de_scaled)
        fl = [a * b for a in lo_e for b in lo_d]
        fu = [a * b for a in up_e for b in up_d]
        top = max(fu)
        top = top if top > 0 else 1.0
        fl = [v / top for v in fl]
        fu = [v / top for v in fu]
        fl = [0.0 if v < _TINY else v for v in fl]
        fu = [0.0 if v < _TINY else v for v in fu]
        if not any(v > 0 for v in fl):
            return self._fallback(e_scaled, de_scaled)
        y = self._y
        sl, su = _sum9(fl), _sum9(fu)
        l0 = _div(_sum9([f * v for f, v in zip(fl, y, strict=True)]), sl)
        lm = _div(_sum9([f * v for f, v in zip(fu, y, strict=True)]), su)
        # Crisp consequents: the right-end sums are the left-end sums (r0 = lm, rm = l0).
        l_in = l0 if l0 < lm else lm
        r_in = lm if lm > l0 else l0
        up_spread = self._y_minus_min
        down_spread = self._max_minus_y
        pl = _sum9([f * v for f, v in zip(fl, up_spread, strict=True)])
        ql = _sum9([f * v for f, v in zip(fu, down_spread, strict=True)])
        pr = _sum9([f * v for f, v in zip(fu, up_spread, strict=True)])
        qr = _sum9([f * v for f, v in zip(fl, down_spread, strict=True)])
        spread = _div(_sum9([u - v for u, v in zip(fu, fl, strict=True)]), su)
        l_out = l_in - spread * _div(pl, sl) * _div(ql, pl + ql)
        r_out = r_in + spread * _div(qr, sl) * _div(pr, pr + qr)
        y_l = 0.5 * (l_out + l_in)
        y_r = 0.5 * (r_in + r_out)
        return 0.5 * (y_l + y_r)
