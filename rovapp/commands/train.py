"""``rovapp train``: fit one classifier on a sonar CSV and write a model file."""

from __future__ import annotations

import argparse
import datetime as dt
import sys
import time
from pathlib import Path
from typing import TextIO

from rovapp.errors import UsageError

__all__ = ["ProgressBar", "register", "run"]

MODELS = ("elm", "felm", "fit2felm", "it2felm-km", "egt2felm")


class ProgressBar:
    """A one-line text progress bar on a stream (stderr), shown once a run passes ``delay_s``.

    Short runs print nothing; long ones (EGT2-FELM, full reports) redraw one line in place.
    """

    def __init__(
        self, total: int, *, label: str = "", delay_s: float = 2.0, stream: TextIO | None = None
    ) -> None:
        self.total = max(1, total)
        self.label = label
        self.delay_s = delay_s
        self.stream = stream if stream is not None else sys.stderr
        self._start = time.perf_counter()
        self._shown = False

    def update(self, done: int, note: str = "") -> None:
        """Redraw with ``done`` of ``total`` steps complete."""
        if not self._shown and time.perf_counter() - self._start < self.delay_s:
            return
        self._shown = True
        width = 30
        filled = int(width * min(done, self.total) / self.total)
        self.stream.write(
            f"\r{self.label} [{'#' * filled}{'.' * (width - filled)}] "
            f"{done}/{self.total} {note}".ljust(79)
        )
        self.stream.flush()

    def close(self) -> None:
        """End the line if anything was drawn."""
        if self._shown:
            self.stream.write("\n")
            self.stream.flush()


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the ``train`` command."""
    parser = subparsers.add_parser(
        "train",
        help="train a wall/corner classifier on a sonar CSV and save it",
        description="Fit one of the paper's classifiers on a sonar data set (docs/dataset.md) "
        "and write a JSON model file (docs/classifier.md).",
    )
    parser.add_argument("--data", required=True, metavar="FILE", help="sonar data-set CSV")
    parser.add_argument(
        "--model",
        required=True,
        choices=MODELS,
        help="which model to train (fit2felm: the paper's)",
    )
    parser.add_argument(
        "--rules",
        type=int,
        default=None,
        metavar="M",
        help="number of fuzzy rules (default 6); for elm, hidden neurons (default 40)",
    )
    parser.add_argument("--seed", type=int, default=0, metavar="N", help="random seed (default 0)")
    parser.add_argument(
        "--recipe",
        choices=("default", "paper"),
        default="default",
        help="hyperparameters: the estimators' defaults, or the paper's (pseudo-inverse, "
        "product t-norm; the shipped contour model's). Default: default",
    )
    parser.add_argument("--out", required=True, metavar="MODEL", help="model file to write (JSON)")
    parser.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    """Handler of ``rovapp train``; returns the exit status."""
    from threadpoolctl import threadpool_limits  # type: ignore[import-untyped]

    from rovapp import __version__
    from rovapp.classifier.dataset import load_sonar_csv
    from rovapp.classifier.evaluation import make_estimator
    from rovapp.classifier.modelfile import save_model

    out = Path(args.out)
    if not out.parent.is_dir():
        raise UsageError(f"{out}: directory {out.parent} does not exist")
    if args.rules is not None and args.rules < 1:
        raise UsageError(f"--rules must be at least 1, got {args.rules}")
    data = load_sonar_csv(Path(args.data))
    bar = ProgressBar(10, label=f"train {args.model}")
    est = make_estimator(
        args.model,
        rules=args.rules,
        random_state=args.seed,
        recipe=args.recipe,
        callback=lambda gen, best: bar.update(gen, f"generation {gen}, fitness {best:.4f}"),
    )
    # Small dense problems: one BLAS thread avoids contention, and is faster here.
    with threadpool_limits(1):
        t0 = time.perf_counter()
        est.fit(data.X, data.y)
        fit_s = time.perf_counter() - t0
        train_acc = float(est.score(data.X, data.y))
    bar.close()
    params = {k: v for k, v in est.get_params().items() if k != "callback"}
    save_model(
        out,
        est.model_,
        estimator=type(est).__name__,
        feature_names=data.feature_names,
        angles_deg=data.angles_deg,
        training={
            "model": args.model,
            "recipe": args.recipe,
            "params": params,
            "n_samples": data.n_samples,
            "class_counts": [int((data.y == c).sum()) for c in (0, 1)],
            "train_accuracy": train_acc,
            "fit_time_s": fit_s,
            "data_file": Path(args.data).name,
            "trained_at": dt.datetime.now(dt.UTC).isoformat(timespec="seconds"),
            "rovapp_version": __version__,
            "command": " ".join(["rovapp", *sys.argv[1:]]) if sys.argv else "",
        },
        data_hash=data.source_hash,
    )
    print(
        f"{type(est).__name__}: {data.n_samples} records, training accuracy {train_acc:.4f}, "
        f"fit {fit_s * 1e3:.1f} ms -> {out}"
    )
    return 0
