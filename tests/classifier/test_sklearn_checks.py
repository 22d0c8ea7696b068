"""Every estimator passes scikit-learn's estimator checks."""

from __future__ import annotations

from sklearn.utils.estimator_checks import parametrize_with_checks

from rovapp.classifier import (
    EGT2FELMClassifier,
    ELMClassifier,
    FELMClassifier,
    FIT2FELMClassifier,
    IT2FELMKMClassifier,
)

ESTIMATORS = [
    ELMClassifier(random_state=0),
    ELMClassifier(solver="ridge", alpha=1e-2, random_state=0),
    FELMClassifier(random_state=0),
    FIT2FELMClassifier(random_state=0),
    FIT2FELMClassifier(solver="auto", random_state=0),
    IT2FELMKMClassifier(n_refits=1, random_state=0),
    # Small and fast: the checks fit dozens of times.
    EGT2FELMClassifier(n_rules=4, n_planes=2, maxiter=2, popsize=1, random_state=0),
]


@parametrize_with_checks(ESTIMATORS)
def test_sklearn_compatible(estimator, check) -> None:  # type: ignore[no-untyped-def]
    check(estimator)
