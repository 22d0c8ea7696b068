"""Interval type-2 fuzzy logic in pure numpy: membership functions, IT2 sets, firing, reducers.

Everything is synchronous and vectorised over samples: arrays of shape (P, ...) in, arrays of
shape (P, ...) out. Building blocks:

* :mod:`rovapp.fuzzy.membership` — type-1 Gaussian, triangular and trapezoidal MFs;
* :mod:`rovapp.fuzzy.sets` — :class:`IT2Gaussian` (uncertain width) and :class:`IT2Triangular`
  (triangle with a footprint of uncertainty);
* :mod:`rovapp.fuzzy.firing` — product-t-norm firing intervals in the log domain;
* :mod:`rovapp.fuzzy.reducers` — ``km``, ``ekm``, ``sc``, ``wu_mendel``, ``nie_tan``.

A two-input IT2 PD controller, for example, evaluates like this::

    e_sets = IT2Triangular.from_fou([-inf, -1, 0], [-1, 0, 1], [0, 1, inf], fou=0.3)
    lo_e, up_e = e_sets.membership(e[:, None])          # (P, 3)
    ...                                                  # same for Δe, combine into (P, M, 2)
    f_lower, f_upper = product_firing(mu_lower, mu_upper)
    y_l, y_r, _ = wu_mendel(consequents, f_lower, f_upper)
    u = 0.5 * (y_l + y_r)
"""

from __future__ import annotations

from rovapp.fuzzy.firing import gaussian_firing_intervals, product_firing, shifted_exp
from rovapp.fuzzy.membership import gaussian, gaussian_log, trapezoidal, triangular
from rovapp.fuzzy.reducers import (
    ReducerWeights,
    WuMendelBounds,
    ekm,
    km,
    km_weights,
    nie_tan,
    sc,
    sc_weights,
    wu_mendel,
)
from rovapp.fuzzy.sets import IT2Gaussian, IT2Triangular

__all__ = [
    "IT2Gaussian",
    "IT2Triangular",
    "ReducerWeights",
    "WuMendelBounds",
    "ekm",
    "gaussian",
    "gaussian_firing_intervals",
    "gaussian_log",
    "km",
    "km_weights",
    "nie_tan",
    "product_firing",
    "sc",
    "sc_weights",
    "shifted_exp",
    "trapezoidal",
    "triangular",
    "wu_mendel",
]
