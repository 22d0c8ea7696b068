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


def _dot9(f: Sequence[float], v: Sequence[float]) -> float:
    # _sum9 of the products f[i] * v[i], without the intermediate list.
    return (
        ((f[0] * v[0] + f[1] * v[1]) + (f[2] * v[2] + f[3] * v[3]))
        + ((f[4] * v[4] + f[5] * v[5]) + (f[6] * v[6] + f[7] * v[7]))
        + f[8] * v[8]
    )


def _div(num: float, den: float) -> float:
    # rovapp.fuzzy._reduce_core._safe_div on scalars.
    return num / den if den > 0 else 0.0


_RAMP, _ONE, _STEP = 0, 1, 2


def _shoulder(a: float, b: float) -> tuple[int, float, float]:
    # How membership._rising(x, a, b) evaluates on one float, decided once: (ramp, a, width),
    # (one, ., .) for a -inf shoulder, (step, b, b) for a zero or non-finite width.
    if a == _NEG_INF:
        return _ONE, 0.0, 0.0
    width = b - a
    if math.isfinite(width) and width > 0:
        return _RAMP, a, width
    return _STEP, b, b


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
        # The six triangles (three upper, three lower) as their two shoulders, each reduced
        # once to what membership._rising computes from (a, b): its kind and the width b - a,
        # so a grade is a few float operations instead of three calls (runs on every reading).
        self._shoulders = [
            (_shoulder(a, b), _shoulder(-c, -b)) for a, b, c in self._upper + self._lower
        ]

    def _grades(self, x: float) -> tuple[list[float], list[float]]:
        grades = []
        nx = -x
        for (kl, al, wl), (kr, ar, wr) in self._shoulders:
            # triangle(x, a, b, c) = min(rising(x, a, b), rising(-x, -c, -b)), written out.
            if kl == _RAMP:
                v = x - al
                v = v if v > 0.0 else 0.0
                v = v if v < wl else wl
                left = v / wl
            elif kl == _ONE:
                left = 1.0
            else:  # a step at b (wl holds b)
                left = 1.0 if x >= wl else 0.0
            if kr == _RAMP:
                v = nx - ar
                v = v if v > 0.0 else 0.0
                v = v if v < wr else wr
                right = v / wr
            elif kr == _ONE:
                right = 1.0
            else:
                right = 1.0 if nx >= wr else 0.0
            grades.append(left if left < right else right)
        h0, h1, h2 = self._height
        return [h0 * grades[3], h1 * grades[4], h2 * grades[5]], grades[:3]

    def infer(self, e_scaled: float, de_scaled: float) -> float:
        """Crisp rule output U(E, ΔE): midpoint of the Wu–Mendel endpoint estimates."""
        lo_e, up_e = self._grades(e_scaled)
        lo_d, up_d = self._grades(de_scaled)
        fu = [a * b for a in up_e for b in up_d]
        top = max(fu)
        top = top if top > 0 else 1.0
        # Products, normalisation and the tiny-cut in one pass each (same operations, in order).
        fl = [0.0 if (v := a * b / top) < _TINY else v for a in lo_e for b in lo_d]
        fu = [0.0 if (v := u / top) < _TINY else v for u in fu]
        if not any(v > 0 for v in fl):
            return self._fallback(e_scaled, de_scaled)
        y = self._y
        sl, su = _sum9(fl), _sum9(fu)
        l0 = _div(_dot9(fl, y), sl)
        lm = _div(_dot9(fu, y), su)
        # Crisp consequents: the right-end sums are the left-end sums (r0 = lm, rm = l0).
        l_in = l0 if l0 < lm else lm
        r_in = lm if lm > l0 else l0
        up_spread = self._y_minus_min
        down_spread = self._max_minus_y
        pl = _dot9(fl, up_spread)
        ql = _dot9(fu, down_spread)
        pr = _dot9(fu, up_spread)
        qr = _dot9(fl, down_spread)
        spread = _div(_sum9([u - v for u, v in zip(fu, fl, strict=True)]), su)
        l_out = l_in - spread * _div(pl, sl) * _div(ql, pl + ql)
        r_out = r_in + spread * _div(qr, sl) * _div(pr, pr + qr)
        y_l = 0.5 * (l_out + l_in)
        y_r = 0.5 * (r_in + r_out)
        return 0.5 * (y_l + y_r)
