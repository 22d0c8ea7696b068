"""The pure-Python one-sample path agrees with the vectorised batch path."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from sklearn.datasets import load_iris

from rovapp.classifier import EGT2FELMClassifier, FELMClassifier, FIT2FELMClassifier
from rovapp.classifier.single import sc_one
from rovapp.classifier.synthetic import synthetic_sonar
from rovapp.fuzzy import sc


@settings(max_examples=300, deadline=None)
@given(
    m=st.integers(1, 8),
    data=st.data(),
)
def test_sc_one_matches_vectorised_sc(m: int, data: st.DataObject) -> None:
    w = data.draw(
        st.lists(st.integers(-3, 3).map(float) | st.floats(-5, 5), min_size=m, max_size=m)
    )
    fu = data.draw(
        st.lists(st.sampled_from([0.0, 1.0]) | st.floats(1e-6, 1), min_size=m, max_size=m)
    )
    r = data.draw(st.lists(st.sampled_from([0.0, 1.0]) | st.floats(0, 1), min_size=m, max_size=m))
    fl = [a * b for a, b in zip(fu, r, strict=True)]
    want_l, want_r = sc(np.array([w]), np.array([fl]), np.array([fu]))
    got_l, got_r = sc_one(w, fl, fu)
    assert got_l == pytest.approx(want_l[0], abs=1e-12)
    assert got_r == pytest.approx(want_r[0], abs=1e-12)


@pytest.mark.parametrize(
    "est",
    [
        FIT2FELMClassifier(random_state=0),
        FELMClassifier(random_state=0),
        EGT2FELMClassifier(n_rules=3, maxiter=2, random_state=0),
    ],
    ids=lambda e: type(e).__name__,
)
def test_one_row_equals_batch(est) -> None:  # type: ignore[no-untyped-def]
    X, y, _ = synthetic_sonar(200, seed=4)
    est.fit(X, y)
    model = est.model_
    batch_s = model.decision_function(X)
    batch_p = model.predict_proba(X)
    for i in range(0, 200, 7):
        np.testing.assert_allclose(
            model.decision_function(X[i : i + 1]), batch_s[i : i + 1], atol=1e-12
        )
        np.testing.assert_allclose(
            model.predict_proba(X[i : i + 1]), batch_p[i : i + 1], atol=1e-12
        )


def test_one_row_multiclass() -> None:
    X, y = load_iris(return_X_y=True)
    model = FIT2FELMClassifier(random_state=0).fit(X, y).model_
    batch = model.predict_proba(X)
    for i in (0, 60, 140):
        np.testing.assert_allclose(model.predict_proba(X[i : i + 1]), batch[i : i + 1], atol=1e-12)


def test_one_row_rejects_wrong_width() -> None:
    X, y, _ = synthetic_sonar(100, seed=4)
    model = FIT2FELMClassifier(random_state=0).fit(X, y).model_
    with pytest.raises(ValueError, match="shape"):
        model.predict_proba(X[:1, :4])
