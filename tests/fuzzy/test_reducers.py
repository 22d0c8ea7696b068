"""Type reducers against brute-force enumeration of every switch point, and pyit2fls."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rovapp.fuzzy import ekm, km, km_weights, nie_tan, sc, sc_weights, wu_mendel

EXACT = {"km": km, "ekm": ekm, "sc": sc}


def brute_endpoint(v: np.ndarray, fl: np.ndarray, fu: np.ndarray, left: bool) -> float:
    """Min (left) or max (right) of the weighted average over all M+1 switch points."""
    order = np.argsort(v, kind="stable")
    v, fl, fu = v[order], fl[order], fu[order]
    values = []
    for k in range(len(v) + 1):
        theta = np.concatenate([fu[:k], fl[k:]] if left else [fl[:k], fu[k:]])
        if theta.sum() > 0:
            values.append(float(theta @ v / theta.sum()))
    if not values:  # nothing fires: the documented [min, max] fallback
        return float(v.min() if left else v.max())
    return min(values) if left else max(values)


def flush(fl: np.ndarray, fu: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The documented semantics: firings below the smallest normal float relative to the
    sample's largest upper firing count as zero."""
    top = fu.max(axis=1, keepdims=True)
    top = np.where(top > 0, top, 1.0)
    tiny = np.finfo(np.float64).tiny
    return np.where(fl / top < tiny, 0.0, fl), np.where(fu / top < tiny, 0.0, fu)


def brute(y: np.ndarray, fl: np.ndarray, fu: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    fl, fu = flush(fl, fu)
    yl, yr = (y[..., 0], y[..., 1]) if y.ndim == 3 else (y, y)
    left = [brute_endpoint(yl[p], fl[p], fu[p], True) for p in range(fl.shape[0])]
    right = [brute_endpoint(yr[p], fl[p], fu[p], False) for p in range(fl.shape[0])]
    return np.array(left), np.array(right)


@st.composite
def cases(draw: st.DrawFn, interval: bool = False) -> tuple[np.ndarray, ...]:
    m = draw(st.integers(1, 9))
    p = draw(st.integers(1, 4))
    ties = draw(st.booleans())
    value = st.integers(-3, 3).map(float) if ties else st.floats(-10, 10)
    y = np.array(draw(st.lists(value, min_size=p * m, max_size=p * m))).reshape(p, m)
    if interval:
        width = np.array(draw(st.lists(st.floats(0, 2), min_size=p * m, max_size=p * m)))
        y = np.stack([y, y + width.reshape(p, m)], axis=-1)
    upper = st.one_of(st.just(0.0), st.just(1.0), st.floats(1e-6, 1.0))
    ratio = st.one_of(st.just(0.0), st.just(1.0), st.floats(0.0, 1.0))
    fu = np.array(draw(st.lists(upper, min_size=p * m, max_size=p * m))).reshape(p, m)
    fl = fu * np.array(draw(st.lists(ratio, min_size=p * m, max_size=p * m))).reshape(p, m)
    return y, fl, fu


def close(a: np.ndarray, b: np.ndarray, scale: np.ndarray) -> bool:
    return bool(np.all(np.abs(a - b) <= 1e-9 * (1.0 + np.abs(scale))))


@pytest.mark.parametrize("name", sorted(EXACT))
@settings(max_examples=300, deadline=None)
@given(case=cases())
def test_exact_reducers_match_enumeration(name: str, case: tuple[np.ndarray, ...]) -> None:
    y, fl, fu = case
    want_l, want_r = brute(y, fl, fu)
    got_l, got_r = EXACT[name](y, fl, fu)
    assert got_l.shape == got_r.shape == (y.shape[0],)
    assert close(got_l, want_l, want_l)
    assert close(got_r, want_r, want_r)


@pytest.mark.parametrize("name", sorted(EXACT))
@settings(max_examples=150, deadline=None)
@given(case=cases(interval=True))
def test_exact_reducers_interval_consequents(name: str, case: tuple[np.ndarray, ...]) -> None:
    y, fl, fu = case
    want_l, want_r = brute(y, fl, fu)
    got_l, got_r = EXACT[name](y, fl, fu)
    assert close(got_l, want_l, want_l)
    assert close(got_r, want_r, want_r)
    assert np.all(got_l <= got_r + 1e-12)


@pytest.mark.parametrize("weights", [sc_weights, km_weights])
@settings(max_examples=200, deadline=None)
@given(case=cases())
def test_weights_reproduce_endpoints(weights, case: tuple[np.ndarray, ...]) -> None:  # type: ignore[no-untyped-def]
    y, fl, fu = case
    r = weights(y, fl, fu)
    want_l, want_r = brute(y, fl, fu)
    np.testing.assert_allclose(r.phi_l.sum(axis=1), 1.0, atol=1e-12)
    np.testing.assert_allclose(r.phi_r.sum(axis=1), 1.0, atol=1e-12)
    assert np.all(r.phi_l >= 0) and np.all(r.phi_r >= 0)
    assert close(np.sum(r.phi_l * y, axis=1), want_l, want_l)
    assert close(np.sum(r.phi_r * y, axis=1), want_r, want_r)


@settings(max_examples=300, deadline=None)
@given(case=cases(interval=True))
def test_wu_mendel_bounds_bracket_exact(case: tuple[np.ndarray, ...]) -> None:
    y, fl, fu = case
    want_l, want_r = brute(y, fl, fu)
    y_l, y_r, b = wu_mendel(y, fl, fu)
    tol = 1e-9 * (1 + np.abs(y).max())
    assert np.all(b.y_l_lower <= want_l + tol) and np.all(want_l <= b.y_l_upper + tol)
    assert np.all(b.y_r_lower <= want_r + tol) and np.all(want_r <= b.y_r_upper + tol)
    np.testing.assert_allclose(y_l, 0.5 * (b.y_l_lower + b.y_l_upper))
    np.testing.assert_allclose(y_r, 0.5 * (b.y_r_lower + b.y_r_upper))


def test_wu_mendel_uses_max_for_inner_right_bound() -> None:
    # pyit2fls 0.9.0 takes the min here; the bound must be the max of the two averages.
    y = np.array([[0.0, 1.0, 4.0]])
    fl = np.array([[0.2, 0.5, 0.1]])
    fu = np.array([[1.0, 0.6, 0.9]])
    _, _, b = wu_mendel(y, fl, fu)
    r0 = float(fu[0] @ y[0] / fu[0].sum())
    rm = float(fl[0] @ y[0] / fl[0].sum())
    assert b.y_r_lower[0] == pytest.approx(max(r0, rm))


@settings(max_examples=200, deadline=None)
@given(case=cases(interval=True))
def test_nie_tan_closed_form(case: tuple[np.ndarray, ...]) -> None:
    y, fl, fu = case
    y_l, y_r = nie_tan(y, fl, fu)
    w = fl + fu
    s = w.sum(axis=1)
    alive = s > 0
    centre = y.mean(axis=-1)
    want = (w * centre).sum(axis=1)[alive] / s[alive]
    np.testing.assert_allclose(0.5 * (y_l + y_r)[alive], want, atol=1e-9)
    np.testing.assert_array_equal(y_l[~alive], y[~alive][..., 0].min(axis=1))


@pytest.mark.parametrize("name", [*sorted(EXACT), "wu_mendel", "nie_tan"])
def test_scale_invariance_and_tiny_firings(name: str) -> None:
    rng = np.random.default_rng(1)
    y = rng.normal(size=(50, 6))
    fu = rng.uniform(0.1, 1.0, size=(50, 6))
    fl = fu * rng.uniform(0.0, 1.0, size=(50, 6))
    reducer = {**EXACT, "wu_mendel": wu_mendel, "nie_tan": nie_tan}[name]
    ref = reducer(y, fl, fu)
    scaled = reducer(y, fl * 1e-200, fu * 1e-200)
    np.testing.assert_allclose(scaled[0], ref[0], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(scaled[1], ref[1], rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("name", sorted(EXACT))
def test_edge_cases_are_defined(name: str) -> None:
    y = np.array([[0.2, 0.2, 0.2], [1.0, 5.0, 3.0], [4.0, -2.0, 7.0], [1.0, 2.0, 3.0]])
    fu = np.array([[0.3, 0.7, 0.1], [0.0, 0.4, 0.9], [0.0, 0.0, 0.0], [0.5, 0.5, 0.5]])
    fl = np.array([[0.3, 0.7, 0.1], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.5, 0.5, 0.5]])
    y_l, y_r = EXACT[name](y, fl, fu)
    # all equal outputs (would toggle forever on an exact-equality stop), all lower zero (exact
    # answer = extremes of the firing rules), nothing firing ([min, max]), type-1 row.
    np.testing.assert_allclose(y_l, [0.2, 3.0, -2.0, 2.0], atol=1e-12)
    np.testing.assert_allclose(y_r, [0.2, 5.0, 7.0, 2.0], atol=1e-12)


def test_shapes_are_checked() -> None:
    with pytest.raises(ValueError, match="f_lower"):
        sc(np.zeros((2, 3)), np.zeros(3), np.zeros(3))
    with pytest.raises(ValueError, match="y must be"):
        km(np.zeros((2, 4)), np.zeros((2, 3)), np.ones((2, 3)))


pyit2fls = pytest.importorskip("pyit2fls")


@pytest.mark.parametrize(
    ("ours", "theirs"), [(km, "KM_algorithm"), (sc, "KM_algorithm"), (ekm, "EIASC_algorithm")]
)
@settings(max_examples=100, deadline=None)
@given(case=cases(interval=True))
def test_against_pyit2fls(ours, theirs: str, case: tuple[np.ndarray, ...]) -> None:  # type: ignore[no-untyped-def]
    y, fl, fu = case
    # pyit2fls trims rules with zero upper firing and returns (0, 0) when none fire; compare
    # where its behaviour is defined the same way as ours (every lower firing positive).
    keep = np.all(fl >= np.finfo(np.float64).tiny, axis=1)
    reference = getattr(pyit2fls, theirs)
    got_l, got_r = ours(y, fl, fu)
    for p in np.flatnonzero(keep):
        iv = np.column_stack([y[p, :, 0], y[p, :, 1], fl[p], fu[p]])
        want_l, want_r = reference(iv)
        assert got_l[p] == pytest.approx(want_l, abs=1e-5 * (1 + abs(want_l)))
        assert got_r[p] == pytest.approx(want_r, abs=1e-5 * (1 + abs(want_r)))
