"""Membership functions, IT2 sets and log-domain firing."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rovapp.fuzzy import (
    IT2Gaussian,
    IT2Triangular,
    gaussian,
    gaussian_firing_intervals,
    product_firing,
    sc,
    trapezoidal,
    triangular,
)

INF = np.inf


def test_gaussian_values() -> None:
    np.testing.assert_allclose(gaussian([0.0, 1.0, -2.0], 0.0, 1.0), np.exp([0, -0.5, -2.0]))


def test_triangular_and_trapezoid_values() -> None:
    x = np.array([-1.0, 0.0, 0.5, 1.0, 1.5, 2.0, 3.0])
    np.testing.assert_allclose(triangular(x, 0.0, 1.0, 2.0), [0, 0, 0.5, 1, 0.5, 0, 0])
    np.testing.assert_allclose(trapezoidal(x, 0.0, 0.5, 1.5, 3.0), [0, 0, 1, 1, 1, 2 / 3, 0])


def test_shoulders_and_vertical_edges() -> None:
    x = np.array([-100.0, -1.0, 0.0, 0.5, 1.0, 100.0])
    np.testing.assert_allclose(triangular(x, -INF, 0.0, 1.0), [1, 1, 1, 0.5, 0, 0])
    np.testing.assert_allclose(triangular(x, 0.0, 1.0, INF), [0, 0, 0, 0.5, 1, 1])
    np.testing.assert_allclose(trapezoidal(x, 0.0, 0.0, 1.0, 1.0), [0, 0, 1, 1, 1, 0])


@settings(max_examples=200, deadline=None)
@given(
    x=st.floats(-5, 5),
    a=st.floats(-3, 0),
    b=st.floats(0, 1),
    c=st.floats(1, 3),
    fou=st.floats(0, 0.99),
    h=st.floats(0.01, 1),
)
def test_it2_triangle_lower_below_upper(
    x: float, a: float, b: float, c: float, fou: float, h: float
) -> None:
    s = IT2Triangular.from_fou(a, b, c, fou=fou, lower_height=h)
    lo, up = s.membership(x)
    assert 0.0 <= lo <= up <= 1.0
    assert s.a <= s.lower_a <= s.b <= s.lower_c <= s.c


def test_it2_triangle_partition_is_vectorised() -> None:
    sets = IT2Triangular.from_fou([-INF, -1.0, 0.0], [-1.0, 0.0, 1.0], [0.0, 1.0, INF], fou=0.5)
    lo, up = sets.membership(np.array([[-2.0], [-0.5], [0.25], [3.0]]))
    assert lo.shape == up.shape == (4, 3)
    np.testing.assert_allclose(up[1], [0.5, 0.5, 0.0])
    np.testing.assert_allclose(lo[1], [0.0, 0.0, 0.0])  # lower feet moved halfway in
    np.testing.assert_allclose(up[0], [1.0, 0.0, 0.0])
    np.testing.assert_allclose(lo[3], [0.0, 0.0, 1.0])


def test_it2_triangle_rejects_bad_parameters() -> None:
    with pytest.raises(ValueError, match="a <= b <= c"):
        IT2Triangular.from_fou(1.0, 0.0, 2.0)
    with pytest.raises(ValueError, match="fou"):
        IT2Triangular.from_fou(0.0, 1.0, 2.0, fou=1.0)
    with pytest.raises(ValueError, match="lower_height"):
        IT2Triangular.from_fou(0.0, 1.0, 2.0, lower_height=0.0)


def test_it2_gaussian_checks_widths() -> None:
    with pytest.raises(ValueError, match="sigma_lower <= sigma_upper"):
        IT2Gaussian.from_arrays([0.0], [2.0], [1.0])
    with pytest.raises(ValueError, match="shape"):
        IT2Gaussian.from_arrays([0.0, 1.0], [1.0], [2.0])
    s = IT2Gaussian.from_arrays([0.0], [1.0], [2.0])
    lo, up = s.membership(np.array([1.5]))
    np.testing.assert_allclose([lo[0], up[0]], np.exp([-1.125, -0.28125]))


def test_gaussian_firing_matches_direct_product() -> None:
    rng = np.random.default_rng(0)
    m, n, p = 4, 3, 20
    sets = IT2Gaussian.from_arrays(
        rng.normal(size=(m, n)), np.full((m, n), 0.8), np.full((m, n), 1.2)
    )
    x = rng.normal(size=(p, n))
    lo, up = sets.membership(x[:, None, :])
    direct_l, direct_u = lo.prod(axis=2), up.prod(axis=2)
    f_l, f_u = gaussian_firing_intervals(sets, x)
    scale = direct_u.max(axis=1, keepdims=True)
    np.testing.assert_allclose(f_l, direct_l / scale, rtol=1e-10)
    np.testing.assert_allclose(f_u, direct_u / scale, rtol=1e-10)
    assert np.all(f_u.max(axis=1) == 1.0)


def test_sixty_inputs_do_not_underflow() -> None:
    # 60 inputs each 6σ1 away: the plain lower product is exp(-1080) = 0; shifted by the upper
    # firing exp(-480) it is exp(-600) ≈ 2.6e-261, still a normal float.
    m, n = 3, 60
    sets = IT2Gaussian.from_arrays(np.zeros((m, n)), np.ones((m, n)), np.full((m, n), 1.5))
    x = np.full((2, n), 6.0)
    lo, _ = sets.membership(x[:, None, :])
    assert np.all(lo.prod(axis=2) == 0.0)
    f_l, f_u = gaussian_firing_intervals(sets, x)
    np.testing.assert_allclose(f_l, np.exp(-600.0), rtol=1e-9)
    assert np.all(f_u == 1.0)
    y = np.array([[0.0, 1.0, 2.0], [0.0, 1.0, 2.0]])
    y_l, y_r = sc(y, f_l, f_u)
    assert np.all(np.isfinite(y_l)) and np.all(np.isfinite(y_r))


def test_product_firing_with_zero_grades() -> None:
    lo = np.array([[[0.5, 0.0], [0.2, 0.4]], [[0.0, 0.0], [0.0, 0.0]]])
    up = np.array([[[1.0, 0.5], [0.4, 0.8]], [[0.0, 0.0], [0.0, 0.0]]])
    f_l, f_u = product_firing(lo, up)
    np.testing.assert_allclose(f_u[0], [1.0, 0.64])
    np.testing.assert_allclose(f_l[0], [0.0, 0.16])
    np.testing.assert_array_equal(f_u[1], [0.0, 0.0])  # nothing fires: zeros, not NaN
