"""``rovapp report table2``: 5-fold CV of the paper's five models, as a Table-II-style table.

``--recipe`` chooses the hyperparameters of every model (``default`` or ``paper``), and the
report names it: in the header line of the text table and in every JSON row.
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from rovapp.commands.train import ProgressBar
from rovapp.errors import UsageError

if TYPE_CHECKING:
    from rovapp.classifier.evaluation import Row

__all__ = ["format_table", "register", "run"]


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the ``report`` command."""
    parser = subparsers.add_parser(
        "report", help="reports on the classifiers (table2: the paper's comparison)"
    )
    actions = parser.add_subparsers(dest="report", metavar="REPORT", required=True)
    t2 = actions.add_parser(
        "table2",
        help="cross-validate EGT2-FELM, IT2-FELM-KM, FIT2-FELM, FELM and ELM on the same folds",
        description="Stratified k-fold cross-validation of the paper's five models on the same "
        "folds: training accuracy, training time, test accuracy (mean ± std over folds) and "
        "prediction time per sample.",
    )
    t2.add_argument("--data", required=True, metavar="FILE", help="sonar data-set CSV")
    t2.add_argument("--folds", type=int, default=5, metavar="K", help="number of folds (default 5)")
    t2.add_argument("--rules", type=int, default=None, metavar="M", help="fuzzy rules (default 6)")
    t2.add_argument("--seed", type=int, default=0, metavar="N", help="fold and model seed")
    t2.add_argument(
        "--recipe",
        choices=("default", "paper"),
        default="default",
        help="hyperparameters of every model: the estimators' defaults, or the paper's "
        "(pseudo-inverse, product t-norm, 40-neuron ELM). Default: default",
    )
    t2.add_argument("--json", action="store_true", help="print the rows as a JSON list instead")
    t2.add_argument(
        "--plot",
        metavar="DIR",
        default=None,
        help="also write confusion_<model>.png and table2_bars.png into DIR",
    )
    t2.set_defaults(handler=run)


NAMES = {
    "egt2felm": "EGT2-FELM",
    "it2felm-km": "IT2-FELM-KM",
    "fit2felm": "FIT2-FELM",
    "felm": "FELM",
    "elm": "ELM",
}


def format_table(rows: Sequence[Row]) -> str:
    """The rows as an aligned text table."""
    columns: tuple[tuple[str, str], ...] = (("model", "<12"), ("train acc", ">9"))
    columns += (("train time", ">11"),)
    columns += (("test acc", ">16"), ("predict/sample", ">15"))
    head = " ".join(format(name, spec) for name, spec in columns)
    lines = [head, "-" * len(head)]
    for r in rows:
        lines.append(
            f"{NAMES.get(r.model, r.model):<12} {r.train_acc:>9.4f} "
            f"{r.train_time_s * 1e3:>8.2f} ms {r.test_acc:>8.4f} ± {r.test_acc_std:.4f} "
            f"{r.predict_us:>9.2f} µs"
        )
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    """Handler of ``rovapp report table2``; returns the exit status."""
    from threadpoolctl import threadpool_limits  # type: ignore[import-untyped]

    from rovapp.classifier.dataset import load_sonar_csv
    from rovapp.classifier.evaluation import MODEL_NAMES, cross_validate_models, make_estimator

    if args.folds < 2:
        raise UsageError(f"--folds must be at least 2, got {args.folds}")
    plot_dir = Path(args.plot) if args.plot else None
    if plot_dir is not None and not plot_dir.is_dir():
        raise UsageError(f"--plot {plot_dir}: not a directory")
    data = load_sonar_csv(Path(args.data))
    counts = [int((data.y == c).sum()) for c in (0, 1)]
    if min(counts) < args.folds:
        raise UsageError(f"{args.data}: too few records of one class for {args.folds} folds")
    estimators = [
        (n, make_estimator(n, rules=args.rules, random_state=args.seed, recipe=args.recipe))
        for n in MODEL_NAMES
    ]
    bar = ProgressBar(len(estimators) * args.folds, label="table2")
    step = [0]

    def progress(model: str, fold: int) -> None:
        bar.update(step[0], f"{NAMES[model]} fold {fold + 1}/{args.folds}")
        step[0] += 1

    with threadpool_limits(1):
        result = cross_validate_models(
            estimators, data.X, data.y, folds=args.folds, seed=args.seed, progress=progress
        )
    bar.update(step[0], "done")
    bar.close()
    if args.json:
        print(json.dumps([r.as_dict() | {"recipe": args.recipe} for r in result.rows], indent=2))
    else:
        print(
            f"{args.data}: {data.n_samples} records ({counts[0]} wall, {counts[1]} corner), "
            f"{args.folds}-fold stratified CV, seed {args.seed}, recipe {args.recipe}"
        )
        print(format_table(result.rows))
    if plot_dir is not None:
        from rovapp.classifier.plots import plot_bars, plot_confusion

        for name, pred in result.oof_pred.items():
            plot_confusion(
                plot_dir / f"confusion_{name}.png",
                result.y_true,
                pred,
                title=f"{NAMES[name]}, out-of-fold",
            )
        plot_bars(plot_dir / "table2_bars.png", result.rows)
    return 0
