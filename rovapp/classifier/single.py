"""One-sample TSK inference in plain Python floats: the on-board path.

numpy costs about a microsecond per call whatever the array size, and the vectorised SC loop
makes dozens of calls, so one 5-input, 6-rule sample takes ~150 µs through the batch path. The
same arithmetic on Python floats takes a small fraction of that. Semantics are those of
:mod:`rovapp.fuzzy.reducers` (SC from the all-upper average, the same edge cases, firings
normalised and flushed below the smallest normal float) so results agree with the batch path
to rounding.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

__all__ = ["SingleSampleTSK", "sc_one"]

_TINY = 2.2250738585072014e-308  # smallest normal float64


def sc_one(w: Sequence[float], fl: Sequence[float], fu: Sequence[float]) -> tuple[float, float]:
    """SC type reduction of one sample: ``(y_l, y_r)`` (see :func:`rovapp.fuzzy.reducers.sc`)."""
    top = max(fu)
    if top <= 0.0:  # nothing fires: [min, max] of the rule outputs
        return min(w), max(w)
    fl = [v / top if v / top >= _TINY else 0.0 for v in fl]
    fu = [v / top if v / top >= _TINY else 0.0 for v in fu]
    b = sum(fl)
    if b <= 0.0:  # no lower firing: extremes of the firing rules (Table I, step 1)
        active = [wj for wj, u in zip(w, fu, strict=True) if u > 0.0]
        return min(active), max(active)
    a = sum(lo * wj for lo, wj in zip(fl, w, strict=True))
    d = [u - lo for u, lo in zip(fu, fl, strict=True)]
    start = sum(u * wj for u, wj in zip(fu, w, strict=True)) / sum(fu)
    out = []
    for left in (True, False):
        y = start
        mask = [True] * len(w)
        for _ in range(len(w) + 1):
            new = [wj < y for wj in w] if left else [wj > y for wj in w]
            if new == mask:
                break
            num, den = a, b
            for dj, wj, on in zip(d, w, new, strict=True):
                if on:
                    num += dj * wj
                    den += dj
            cand = num / den
            if (cand > y) if left else (cand < y):  # rounding, not progress: stop
                break
            y, mask = cand, new
        out.append(y)
    return out[0], out[1]


@dataclass(frozen=True)
class SingleSampleTSK:
    """A :class:`~rovapp.classifier.models.TSKModel` flattened to Python lists for one sample.

    Attributes:
        x_mean: training mean per input.
        x_scale: training scale per input.
        means: rule centres, M lists of N.
        inv_lower: 1/σ_lower per plane, K × M × N.
        inv_upper: 1/σ_upper per plane.
        plane_weights: K weights.
        consequents: C × M × D.
        bias: constant consequent term.
        reducer: ``"sc"``/``"km"`` (same value), ``"nie_tan"`` or ``"type1"``.
    """

    x_mean: list[float]
    x_scale: list[float]
    means: list[list[float]]
    inv_lower: list[list[list[float]]]
    inv_upper: list[list[list[float]]]
    plane_weights: list[float]
    consequents: list[list[list[float]]]
    bias: bool
    reducer: str

    def decision(self, x: Sequence[float]) -> list[float]:
        """Crisp output per model output channel for one raw input vector."""
        z = [(v - m) / s for v, m, s in zip(x, self.x_mean, self.x_scale, strict=True)]
        xt = [1.0, *z] if self.bias else z
        ws = [
            [sum(q * v for q, v in zip(rule, xt, strict=True)) for rule in out]
            for out in self.consequents
        ]
        result = [0.0] * len(ws)
        for pw, inv_lo, inv_up in zip(
            self.plane_weights, self.inv_lower, self.inv_upper, strict=True
        ):
            log_lo, log_up = [], []
            for mean, il, iu in zip(self.means, inv_lo, inv_up, strict=True):
                s_lo = s_up = 0.0
                for zd, md, a, b in zip(z, mean, il, iu, strict=True):
                    diff = zd - md
                    s_lo += (diff * a) ** 2
                    s_up += (diff * b) ** 2
                log_lo.append(-0.5 * s_lo)
                log_up.append(-0.5 * s_up)
            shift = max(log_up)
            fl = [math.exp(v - shift) for v in log_lo]
            fu = [math.exp(v - shift) for v in log_up]
            for c, w in enumerate(ws):
                result[c] += pw * self._reduce(w, fl, fu)
        return result

    def proba(self, x: Sequence[float]) -> list[float]:
        """Class probabilities of one sample, as :func:`rovapp.classifier.models.probabilities`."""
        s = self.decision(x)
        if len(s) == 1:
            p1 = 0.5 * (1.0 + math.tanh(s[0]))
            return [1.0 - p1, p1]
        top = max(s)
        e = [math.exp(2.0 * (v - top)) for v in s]
        total = sum(e)
        return [v / total for v in e]

    def _reduce(self, w: list[float], fl: list[float], fu: list[float]) -> float:
        if self.reducer in ("sc", "km"):
            y_l, y_r = sc_one(w, fl, fu)
            return 0.5 * (y_l + y_r)
        weights = fu if self.reducer == "type1" else [a + b for a, b in zip(fl, fu, strict=True)]
        return sum(g * v for g, v in zip(weights, w, strict=True)) / sum(weights)
