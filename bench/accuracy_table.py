"""Accuracy and training time of FIT2-FELM against every baseline, on the same folds.

Run: .venv/bin/python bench/accuracy_table.py [--recipes]

Data sets: the shipped sonar set (data/sonar_788.csv; a synthetic 788 × 5 set if absent) and
scikit-learn's bundled breast cancer, iris and wine. Models: the paper's five plus logistic
regression and an RBF SVM tuned by an inner 3-fold grid search on each training fold. All
models see the same stratified 5-fold split (seed 0). ``--recipes`` also compares FIT2-FELM
training recipes (docs/classifier.md).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
from sklearn.datasets import load_breast_cancer, load_iris, load_wine
from sklearn.linear_model import LogisticRegression
from sklearn.model_selection import GridSearchCV
from sklearn.pipeline import make_pipeline
from sklearn.preprocessing import StandardScaler
from sklearn.svm import SVC
from threadpoolctl import threadpool_limits

from rovapp.classifier import FIT2FELMClassifier, load_sonar_csv
from rovapp.classifier.evaluation import MODEL_NAMES, cross_validate_models, make_estimator
from rovapp.classifier.synthetic import synthetic_sonar

DATA = Path(__file__).resolve().parent.parent / "data" / "sonar_788.csv"


def datasets() -> list[tuple[str, np.ndarray, np.ndarray]]:
    if DATA.exists():
        ds = load_sonar_csv(DATA)
        sonar = ("sonar_788", ds.X, ds.y)
    else:
        X, y, _ = synthetic_sonar(788, seed=0)
        sonar = ("synthetic_sonar", X, y)
    out = [sonar]
    for name, loader in (
        ("breast_cancer", load_breast_cancer),
        ("iris", load_iris),
        ("wine", load_wine),
    ):
        X, y = loader(return_X_y=True)
        out.append((name, X.astype(np.float64), y))
    return out


def baselines() -> list[tuple[str, object]]:
    svm = GridSearchCV(
        make_pipeline(StandardScaler(), SVC(kernel="rbf")),
        {"svc__C": [0.1, 1, 10, 100], "svc__gamma": ["scale", 0.01, 0.1, 1]},
        cv=3,
    )
    return [
        *((n, make_estimator(n, random_state=0)) for n in MODEL_NAMES),
        ("fit2felm solver=auto", FIT2FELMClassifier(solver="auto", random_state=0)),
        ("logreg", make_pipeline(StandardScaler(), LogisticRegression(max_iter=2000))),
        ("svm-rbf-tuned", svm),
    ]


def recipes() -> list[tuple[str, object]]:
    return [
        ("NT fit -> SC (n_refits=0)", FIT2FELMClassifier(n_refits=0, random_state=0)),
        ("1 refit, best by SC MSE", FIT2FELMClassifier(n_refits=1, random_state=0)),
        ("3 refits (default)", FIT2FELMClassifier(n_refits=3, random_state=0)),
        ("8 refits", FIT2FELMClassifier(n_refits=8, random_state=0)),
        ("3 refits, ridge 1e-2", FIT2FELMClassifier(solver="ridge", alpha=1e-2, random_state=0)),
        ("3 refits, solver=auto (LOO ridge)", FIT2FELMClassifier(solver="auto", random_state=0)),
        ("3 refits, no bias (paper rule)", FIT2FELMClassifier(bias=False, random_state=0)),
        ("3 refits, fou=0 (type-1 widths)", FIT2FELMClassifier(fou=0.0, random_state=0)),
        ("3 refits, fou=8", FIT2FELMClassifier(fou=8.0, random_state=0)),
    ]


def table(title: str, models: list[tuple[str, object]]) -> None:
    print(f"\n## {title}\n")
    print("| data | model | train acc | test acc (mean ± std) | fit time / fold |")
    print("|---|---|---|---|---|")
    for dname, X, y in datasets():
        result = cross_validate_models(models, X, y, folds=5, seed=0)  # type: ignore[arg-type]
        best = max(r.test_acc for r in result.rows)
        for r in result.rows:
            mark = " **best**" if r.test_acc == best else ""
            print(
                f"| {dname} | {r.model} | {r.train_acc:.4f} | {r.test_acc:.4f} ± "
                f"{r.test_acc_std:.4f}{mark} | {r.train_time_s * 1e3:.1f} ms |"
            )
        sys.stdout.flush()


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--recipes", action="store_true", help="also compare training recipes")
    parser.add_argument("--only-recipes", action="store_true")
    args = parser.parse_args()
    with threadpool_limits(1):
        if not args.only_recipes:
            table("All models, stratified 5-fold CV, seed 0", baselines())
        if args.recipes or args.only_recipes:
            table("FIT2-FELM training recipes, same folds", recipes())


if __name__ == "__main__":
    main()
