"""Behaviour of the estimators beyond the scikit-learn contract."""

from __future__ import annotations

import numpy as np
import pytest
from sklearn.datasets import load_iris

from rovapp.classifier import (
    EGT2FELMClassifier,
    ELMClassifier,
    FELMClassifier,
    FIT2FELMClassifier,
    IT2FELMKMClassifier,
)
from rovapp.classifier.synthetic import synthetic_sonar
from rovapp.classifier.training import (
    RIDGE_GRID,
    design_matrix,
    select_ridge_alpha,
    solve_least_squares,
)
from rovapp.fuzzy import sc


@pytest.fixture(scope="module")
def sonar() -> tuple[np.ndarray, np.ndarray]:
    X, y, _ = synthetic_sonar(300, seed=1)
    return X, y


def test_synthetic_set_has_both_classes(sonar: tuple[np.ndarray, np.ndarray]) -> None:
    _, y = sonar
    assert 0.2 < y.mean() < 0.8


@pytest.mark.parametrize(
    "est",
    [
        ELMClassifier(random_state=0),
        FELMClassifier(random_state=0),
        FIT2FELMClassifier(random_state=0),
        IT2FELMKMClassifier(random_state=0),
        EGT2FELMClassifier(n_rules=4, maxiter=3, random_state=0),
    ],
    ids=lambda e: type(e).__name__,
)
def test_learns_the_synthetic_sonar_task(sonar: tuple[np.ndarray, np.ndarray], est) -> None:  # type: ignore[no-untyped-def]
    X, y = sonar
    est.fit(X[:200], y[:200])
    assert est.score(X[200:], y[200:]) > 0.85


def test_sc_and_km_models_predict_the_same(sonar: tuple[np.ndarray, np.ndarray]) -> None:
    X, y = sonar
    a = FIT2FELMClassifier(random_state=3).fit(X, y)
    b = IT2FELMKMClassifier(random_state=3).fit(X, y)
    np.testing.assert_allclose(a.decision_function(X), b.decision_function(X), atol=1e-9)


def test_model_output_is_the_sc_reduction_of_its_rules(
    sonar: tuple[np.ndarray, np.ndarray],
) -> None:
    X, y = sonar
    est = FIT2FELMClassifier(n_rules=4, random_state=0).fit(X, y)
    m = est.model_
    z = (X - m.x_mean) / m.x_scale
    w = m.rule_outputs(m.regressors(z))[:, 0, :]
    # Firing by the direct product of Eq. 3 memberships (no log domain), then Table I.
    diff = z[:, None, :] - m.means
    fl = np.exp(-0.5 * (diff / m.sigma_lower[0]) ** 2).prod(axis=2)
    fu = np.exp(-0.5 * (diff / m.sigma_upper[0]) ** 2).prod(axis=2)
    y_l, y_r = sc(w, fl, fu)
    np.testing.assert_allclose(est.decision_function(X), 0.5 * (y_l + y_r), atol=1e-10)


def test_refits_never_worsen_the_kept_training_loss(sonar: tuple[np.ndarray, np.ndarray]) -> None:
    X, y = sonar
    est = FIT2FELMClassifier(n_refits=4, random_state=0).fit(X, y)
    history = est.training_mse_
    assert len(history) == 5
    z = (X - est.model_.x_mean) / est.model_.x_scale
    t = np.where(y == 1, 1.0, -1.0)
    kept = float(np.mean((est.model_.decision_function(X) - t) ** 2))
    assert kept == pytest.approx(min(history))
    assert z.shape == X.shape


def test_fou_does_not_collapse_in_high_dimension() -> None:
    rng = np.random.default_rng(0)
    X = rng.normal(size=(200, 60))
    y = (X[:, 0] + X[:, 1] > 0).astype(int)
    est = FIT2FELMClassifier(random_state=0).fit(X, y)
    m = est.model_
    z = (X - m.x_mean) / m.x_scale
    fl, fu = m.plane_firings(z)[0]
    ratio = np.median((fl / fu)[fu > 1e-300])
    # A fixed σ2/σ1 = 1.5 gives ~1e-16 here (notes §0.4); σ2 = σ1·sqrt(1 + κ/N) keeps it O(1).
    assert ratio > 1e-3


def test_multiclass_one_output_per_class() -> None:
    X, y = load_iris(return_X_y=True)
    for est in (FIT2FELMClassifier(random_state=0), ELMClassifier(random_state=0)):
        est.fit(X, y)
        assert est.decision_function(X).shape == (150, 3)
        proba = est.predict_proba(X)
        np.testing.assert_allclose(proba.sum(axis=1), 1.0)
        assert est.score(X, y) > 0.9


def test_binary_targets_and_labels(sonar: tuple[np.ndarray, np.ndarray]) -> None:
    X, y = sonar
    names = np.where(y == 1, "corner", "wall")
    est = FIT2FELMClassifier(random_state=0).fit(X, names)
    assert list(est.classes_) == ["corner", "wall"]
    assert set(est.predict(X)) <= {"corner", "wall"}
    # Positive decision means classes_[1].
    s = est.decision_function(X)
    assert np.all((s > 0) == (est.predict(X) == "wall"))


def test_pinv_and_ridge_solvers_agree_as_alpha_vanishes() -> None:
    rng = np.random.default_rng(2)
    H = rng.normal(size=(50, 8))
    T = rng.normal(size=(50, 1))
    np.testing.assert_allclose(
        solve_least_squares(H, T, 0.0), solve_least_squares(H, T, 1e-10), atol=1e-6
    )
    wide = rng.normal(size=(5, 8))  # fewer rows than columns: dual form
    q = solve_least_squares(wide, T[:5], 1e-9)
    np.testing.assert_allclose(wide @ q, T[:5], atol=1e-6)


def test_loo_alpha_matches_brute_force_leave_one_out() -> None:
    rng = np.random.default_rng(5)
    H = rng.normal(size=(30, 6))
    T = H @ rng.normal(size=(6, 1)) + rng.normal(scale=2.0, size=(30, 1))
    grid = (1e-4, 1e-1, 1.0, 10.0, 100.0)

    def loo(alpha: float) -> float:
        errs = []
        for i in range(30):
            keep = np.arange(30) != i
            q = solve_least_squares(H[keep], T[keep], alpha)
            errs.append(float(((H[i] @ q)[0] - T[i, 0]) ** 2))
        return float(np.mean(errs))

    assert select_ridge_alpha(H, T, grid) == min(grid, key=loo)


def test_auto_solver_records_its_alpha(sonar: tuple[np.ndarray, np.ndarray]) -> None:
    est = FIT2FELMClassifier(solver="auto", random_state=0).fit(*sonar)
    assert est.alpha_ in RIDGE_GRID
    assert FIT2FELMClassifier.recipe("paper", random_state=0).fit(*sonar).alpha_ == 0.0


def test_design_matrix_layout() -> None:
    phi = np.array([[0.25, 0.75]])
    xt = np.array([[1.0, 2.0, 3.0]])
    np.testing.assert_allclose(design_matrix(phi, xt), [[0.25, 0.5, 0.75, 0.75, 1.5, 2.25]])


@pytest.mark.parametrize(
    ("est", "match"),
    [
        (FIT2FELMClassifier(n_rules=0), "n_rules"),
        (FIT2FELMClassifier(solver="qr"), "solver"),
        (FIT2FELMClassifier(solver="ridge", alpha=0.0), "alpha"),
        (ELMClassifier(n_hidden=0), "n_hidden"),
        (EGT2FELMClassifier(holdout=1.5), "holdout"),
    ],
)
def test_bad_parameters(sonar: tuple[np.ndarray, np.ndarray], est, match: str) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(ValueError, match=match):
        est.fit(*sonar)


def test_egt2_reports_progress(sonar: tuple[np.ndarray, np.ndarray]) -> None:
    seen: list[int] = []
    X, y = sonar
    EGT2FELMClassifier(
        n_rules=3, maxiter=3, callback=lambda g, f: seen.append(g), random_state=0
    ).fit(X, y)
    assert seen[:3] == [1, 2, 3]
