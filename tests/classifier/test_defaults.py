"""The defaults are the robust recipe; the paper's recipe is one argument away."""

from __future__ import annotations

import math

import numpy as np
import pytest
from sklearn.datasets import make_classification
from sklearn.model_selection import StratifiedKFold, cross_val_score

from rovapp.classifier import (
    EGT2FELMClassifier,
    ELMClassifier,
    FELMClassifier,
    FIT2FELMClassifier,
    IT2FELMKMClassifier,
)
from rovapp.classifier.base import BaseClassifier
from rovapp.classifier.evaluation import MODEL_NAMES, make_estimator

FUZZY = [FIT2FELMClassifier, IT2FELMKMClassifier, FELMClassifier]


@pytest.fixture(scope="module")
def wide() -> tuple[np.ndarray, np.ndarray]:
    # 60 inputs, 8 informative: the shape of the real sonar problem, seeded.
    X, y = make_classification(
        n_samples=240,
        n_features=60,
        n_informative=8,
        n_redundant=8,
        flip_y=0.0,
        class_sep=1.5,
        random_state=3,
    )
    return X, y


def _cv(est: BaseClassifier, X: np.ndarray, y: np.ndarray) -> float:
    cv = StratifiedKFold(5, shuffle=True, random_state=0)
    return float(cross_val_score(est, X, y, cv=cv).mean())


@pytest.mark.parametrize("cls", FUZZY, ids=lambda c: c.__name__)
def test_fuzzy_defaults_work_in_60_dimensions_where_the_paper_recipe_collapses(
    wide: tuple[np.ndarray, np.ndarray], cls: type[BaseClassifier]
) -> None:
    X, y = wide
    default = _cv(cls(random_state=0), X, y)
    paper = _cv(cls.recipe("paper", random_state=0), X, y)
    # Measured: defaults 0.875 (FELM 0.883), paper 0.64 (FELM 0.60); chance is 0.5.
    assert default > 0.8, default
    assert paper < 0.7, paper


def test_elm_defaults_work_in_60_dimensions(wide: tuple[np.ndarray, np.ndarray]) -> None:
    X, y = wide
    default = _cv(ELMClassifier(random_state=0), X, y)
    paper = _cv(ELMClassifier.recipe("paper", random_state=0), X, y)
    assert default > 0.8, default  # measured 0.846
    assert default >= paper  # measured 0.800


def test_egt2_defaults_work_in_60_dimensions(wide: tuple[np.ndarray, np.ndarray]) -> None:
    X, y = wide
    est = EGT2FELMClassifier(n_rules=3, maxiter=2, random_state=0).fit(X[:180], y[:180])
    assert est.score(X[180:], y[180:]) > 0.75  # measured 0.85


def test_mean_firing_keeps_rules_shared_and_the_fou_open(
    wide: tuple[np.ndarray, np.ndarray],
) -> None:
    X, y = wide
    for recipe, shared in (("default", True), ("paper", False)):
        m = FIT2FELMClassifier.recipe(recipe, random_state=0).fit(X, y).model_
        fl, fu = m.plane_firings((X - m.x_mean) / m.x_scale)[0]
        top = np.median((fu / fu.sum(axis=1, keepdims=True)).max(axis=1))
        ratio = float(np.median(fl / fu))
        if shared:
            # Several rules fire on each sample, and f_lower/f_upper is neither 0 nor 1.
            assert top < 0.6, top
            assert 0.05 < ratio < 0.95, ratio
        else:
            # The product of 60 grades: the nearest rule takes (almost) all the firing.
            assert top > 0.99, top


def test_mean_conjunction_is_the_product_with_widths_times_sqrt_n(
    wide: tuple[np.ndarray, np.ndarray],
) -> None:
    X, y = wide
    n = X.shape[1]
    mean = FIT2FELMClassifier(width=0.7, fou=2.0, random_state=1).fit(X, y)
    prod = FIT2FELMClassifier(
        conjunction="product", width=0.7 * math.sqrt(n), fou=2.0 * n, random_state=1
    ).fit(X, y)
    np.testing.assert_allclose(mean.model_.sigma_upper, prod.model_.sigma_upper, rtol=1e-12)
    np.testing.assert_allclose(mean.decision_function(X), prod.decision_function(X), atol=1e-8)


@pytest.mark.parametrize(
    "cls",
    [*FUZZY, ELMClassifier, EGT2FELMClassifier],
    ids=lambda c: c.__name__,
)
def test_recipe_sets_only_parameters(cls: type[BaseClassifier]) -> None:
    assert cls.recipe().get_params() == cls().get_params()
    paper = cls.recipe("paper", random_state=4).get_params()
    assert paper == cls().get_params() | cls.PAPER_PARAMS | {"random_state": 4}
    assert cls.PAPER_PARAMS["solver"] == "pinv"
    assert cls().get_params()["solver"] == "auto"
    with pytest.raises(ValueError, match="recipe"):
        cls.recipe("fast")


def test_paper_recipe_is_the_previous_fit2felm_defaults() -> None:
    # The settings that trained rovapp/data/contour-fit2felm.json (its training.params).
    p = FIT2FELMClassifier.recipe("paper").get_params()
    assert {k: p[k] for k in ("n_rules", "width", "fou", "bias", "solver", "alpha")} == {
        "n_rules": 6,
        "width": 1.0,
        "fou": 2.0,
        "bias": True,
        "solver": "pinv",
        "alpha": 1e-6,
    }
    assert p["conjunction"] == "product" and p["n_refits"] == 3


@pytest.mark.parametrize("name", MODEL_NAMES)
def test_make_estimator_recipes(name: str) -> None:
    default = make_estimator(name, recipe="default").get_params()
    paper = make_estimator(name, recipe="paper").get_params()
    assert default["solver"] == "auto" and paper["solver"] == "pinv"
    if name == "elm":
        assert (default["n_hidden"], paper["n_hidden"]) == (200, 40)
    with pytest.raises(ValueError, match="recipe"):
        make_estimator(name, recipe="fast")


@pytest.mark.parametrize(
    ("est", "match"),
    [
        (FIT2FELMClassifier(conjunction="min"), "conjunction"),
        (EGT2FELMClassifier(conjunction="min"), "conjunction"),
        (ELMClassifier(input_scale="big"), "input_scale"),
    ],
    ids=["fit2felm", "egt2felm", "elm"],
)
def test_bad_new_parameters(
    wide: tuple[np.ndarray, np.ndarray], est: BaseClassifier, match: str
) -> None:
    with pytest.raises(ValueError, match=match):
        est.fit(*wide)
