"""Classifier speed: 5-fold CV and prediction of the paper's five models, type-reducer ratios.

scikit-learn (the estimators' base) and pyit2fls (the reference KM) are development
dependencies: both are imported lazily and a missing one turns its figures into a note.
"""

from __future__ import annotations

import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from rovapp.bench.common import best_of, skipped

__all__ = ["classifier_figures", "reducer_figures"]

DATA = Path("data") / "sonar_788.csv"


def _dataset(quick: bool) -> tuple[np.ndarray, np.ndarray, str]:
    from rovapp.classifier import load_sonar_csv  # noqa: PLC0415
    from rovapp.classifier.synthetic import synthetic_sonar  # noqa: PLC0415

    if DATA.exists() and not quick:
        ds = load_sonar_csv(DATA)
        return ds.X, ds.y, f"{DATA.name} ({ds.n_samples} x {ds.X.shape[1]})"
    n = 200 if quick else 788
    X, y, _ = synthetic_sonar(n, seed=0)
    return X, y, f"synthetic {n} x {X.shape[1]}"


def classifier_figures(quick: bool = False) -> dict[str, Any]:
    """5-fold CV time and single/batch prediction of every model of Table II.

    Args:
        quick: a 200-sample synthetic set and single repeats (for tests and smoke runs).

    Returns:
        ``{"data": ..., "models": {name: {cv_ms, predict_single_us, predict_batch_per_s}}}``,
        or a ``skipped`` note without scikit-learn.
    """
    try:
        from threadpoolctl import threadpool_limits  # type: ignore[import-untyped]  # noqa: PLC0415

        from rovapp.classifier.evaluation import (  # noqa: PLC0415
            MODEL_NAMES,
            cross_validate_models,
            make_estimator,
        )
    except ImportError as exc:
        return skipped(f"scikit-learn not installed ({exc.name}): no classifier figures")
    X, y, source = _dataset(quick)
    models: dict[str, Any] = {}
    with threadpool_limits(1):
        for name in MODEL_NAMES:
            est = make_estimator(name, random_state=0)
            if quick and name == "egt2felm":
                # Its evolutionary search dominates a smoke run; one generation shows the shape.
                est.set_params(maxiter=1)
            models[name] = _model_figures(name, est, X, y, quick, cross_validate_models)
        models["fit2felm"] |= _onboard(X, y, quick)
    return {"data": source, "models": models}


def _model_figures(
    name: str, est: Any, X: np.ndarray, y: np.ndarray, quick: bool, cross_validate: Any
) -> dict[str, float]:
    repeat = 1 if quick else 3
    x1 = X[:1].copy()
    big = np.tile(X, (4 if quick else 64, 1))
    cv = best_of(lambda: cross_validate([(name, est)], X, y, folds=5), repeat=repeat)
    est.fit(X, y)
    single = best_of(lambda: est.predict_proba(x1), repeat=repeat, number=50 if quick else 500)
    batch = best_of(lambda: est.predict_proba(big), repeat=repeat)
    return {
        "cv_5fold_ms": cv * 1e3,
        "predict_single_us": single * 1e6,
        "predict_batch_samples_per_s": big.shape[0] / batch,
    }


def _onboard(X: np.ndarray, y: np.ndarray, quick: bool) -> dict[str, Any]:
    # The on-board path: the model file the contour behaviour loads, without sklearn checks.
    from rovapp.classifier import FIT2FELMClassifier, load_model, save_model  # noqa: PLC0415

    est = FIT2FELMClassifier(n_rules=6, random_state=0).fit(X, y)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "fit2felm.json"
        names = [str(i) for i in range(X.shape[1])]
        save_model(path, est.model_, estimator="FIT2FELMClassifier", feature_names=names)
        onboard = load_model(path)
    x1 = X[:1].copy()
    big = np.tile(X, (4 if quick else 64, 1))
    single = best_of(lambda: onboard.predict_proba(x1), repeat=3, number=200 if quick else 2000)
    batch = best_of(lambda: onboard.decision_function(big), repeat=3)
    return {
        "onboard_predict_single_us": single * 1e6,
        "onboard_predict_batch_samples_per_s": big.shape[0] / batch,
    }


def reducer_figures(quick: bool = False) -> dict[str, Any]:
    """Per-sample cost of the type reducers (P = 788 samples, M = 6 rules) and their ratios.

    ``sc`` (the paper's closed form), ``km`` (exact Karnik–Mendel) and pyit2fls's
    ``KM_algorithm`` (when installed) are timed in the same run; the ratios are the figures.
    """
    from rovapp.fuzzy import ekm, km, sc, wu_mendel  # noqa: PLC0415

    rng = np.random.default_rng(0)
    p, m = (200 if quick else 788), 6
    w = rng.normal(size=(p, m))
    fu = rng.uniform(0.05, 1.0, size=(p, m))
    fl = fu * rng.uniform(0.0, 1.0, size=(p, m))
    number = 2 if quick else 20
    us = {
        "sc": best_of(lambda: sc(w, fl, fu), number=number) / p * 1e6,
        "km": best_of(lambda: km(w, fl, fu), number=number) / p * 1e6,
        "ekm": best_of(lambda: ekm(w, fl, fu), number=number) / p * 1e6,
        "wu_mendel": best_of(lambda: wu_mendel(w, fl, fu), number=number) / p * 1e6,
    }
    out: dict[str, Any] = {"samples": p, "rules": m, "per_sample_us": us}
    out["ratios"] = {"km/sc": us["km"] / us["sc"]}
    try:
        import pyit2fls  # noqa: PLC0415 - optional development dependency
    except ImportError:
        out["pyit2fls"] = "pyit2fls not installed: no comparison with its KM_algorithm"
        return out
    intervals = [np.column_stack([w[i], w[i], fl[i], fu[i]]) for i in range(p)]

    def reference() -> None:
        for a in intervals:
            pyit2fls.KM_algorithm(a)

    us["pyit2fls_km"] = best_of(reference, repeat=1 if quick else 3) / p * 1e6
    out["ratios"]["pyit2fls_km/sc"] = us["pyit2fls_km"] / us["sc"]
    out["ratios"]["pyit2fls_km/km"] = us["pyit2fls_km"] / us["km"]
    return out
