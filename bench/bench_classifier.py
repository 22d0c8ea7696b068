"""Speed of FIT2-FELM and the type reducers (prints numbers; no assertions).

Run: .venv/bin/python bench/bench_classifier.py
Targets (issue 4): 5-fold CV of FIT2-FELM (6 rules, 788 × 5) ≤ 50 ms; single-sample
prediction ≤ 30 µs; batch prediction ≥ 500k samples/s; sc vs km vs pyit2fls KM per sample.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
from threadpoolctl import threadpool_limits

from rovapp.classifier import FIT2FELMClassifier, load_model, load_sonar_csv, save_model
from rovapp.classifier.evaluation import cross_validate_models
from rovapp.classifier.synthetic import synthetic_sonar
from rovapp.fuzzy import ekm, km, sc, wu_mendel

DATA = Path(__file__).resolve().parent.parent / "data" / "sonar_788.csv"


def best_of(fn, repeat: int = 7, number: int = 1) -> float:  # type: ignore[no-untyped-def]
    """Best wall time of ``number`` calls, over ``repeat`` runs, per call (seconds)."""
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        for _ in range(number):
            fn()
        times.append((time.perf_counter() - t0) / number)
    return min(times)


def main() -> None:
    if DATA.exists():
        ds = load_sonar_csv(DATA)
        X, y, source = ds.X, ds.y, f"{DATA.name} ({ds.n_samples} records)"
    else:
        X, y, _ = synthetic_sonar(788, seed=0)
        source = "synthetic 788 x 5"
    print(f"data: {source}")
    est = FIT2FELMClassifier(n_rules=6, random_state=0)

    cv = best_of(lambda: cross_validate_models([("fit2felm", est)], X, y, folds=5), repeat=5)
    print(
        f"FIT2-FELM 6 rules, full 5-fold CV (fit, predict test + train folds): {cv * 1e3:.1f} ms"
        "   [target <= 50 ms]"
    )
    est0 = FIT2FELMClassifier(n_rules=6, n_refits=0, random_state=0)
    cv0 = best_of(lambda: cross_validate_models([("fit2felm", est0)], X, y, folds=5), repeat=5)
    print(f"  same with n_refits=0 (NT fit, SC inference): {cv0 * 1e3:.1f} ms")

    est.fit(X, y)
    tmp = Path("/tmp") if Path("/tmp").is_dir() else Path(".")
    path = tmp / "bench_fit2felm.json"
    save_model(
        path, est.model_, estimator="FIT2FELMClassifier", feature_names=list(map(str, range(5)))
    )
    onboard = load_model(path)
    x1 = X[:1].copy()
    single = best_of(lambda: onboard.predict_proba(x1), repeat=7, number=2000)
    print(
        f"single-sample predict_proba (loaded model file, on-board path): {single * 1e6:.1f} µs"
        "   [target <= 30 µs]"
    )
    single_sk = best_of(lambda: est.predict_proba(x1), repeat=5, number=500)
    print(f"  via the scikit-learn estimator (input validation included): {single_sk * 1e6:.1f} µs")
    big = np.tile(X, (64, 1))
    batch = best_of(lambda: onboard.decision_function(big), repeat=5)
    print(
        f"batch prediction, {big.shape[0]} samples: {big.shape[0] / batch / 1e3:.0f}k samples/s"
        "   [target >= 500k/s]"
    )

    rng = np.random.default_rng(0)
    p, m = 788, 6
    w = rng.normal(size=(p, m))
    fu = rng.uniform(0.05, 1.0, size=(p, m))
    fl = fu * rng.uniform(0.0, 1.0, size=(p, m))
    t_sc = best_of(lambda: sc(w, fl, fu), number=20) / p
    t_km = best_of(lambda: km(w, fl, fu), number=20) / p
    t_ekm = best_of(lambda: ekm(w, fl, fu), number=20) / p
    t_wm = best_of(lambda: wu_mendel(w, fl, fu), number=20) / p
    print(
        f"reducers, P={p}, M={m}, per sample: sc {t_sc * 1e6:.2f} µs, km {t_km * 1e6:.2f} µs, "
        f"ekm {t_ekm * 1e6:.2f} µs, wu_mendel {t_wm * 1e6:.2f} µs; km/sc = {t_km / t_sc:.2f}"
    )
    try:
        import pyit2fls  # noqa: PLC0415 - optional dependency
    except ImportError:
        print("pyit2fls not installed: no comparison")
        return
    iv = [np.column_stack([w[i], w[i], fl[i], fu[i]]) for i in range(p)]

    def ref() -> None:
        for a in iv:
            pyit2fls.KM_algorithm(a)

    t_ref = best_of(ref, repeat=3) / p
    print(
        f"pyit2fls KM_algorithm per sample: {t_ref * 1e6:.1f} µs; "
        f"pyit2fls KM / our sc = {t_ref / t_sc:.0f}x, / our km = {t_ref / t_km:.0f}x"
    )


if __name__ == "__main__":
    with threadpool_limits(1):
        main()
