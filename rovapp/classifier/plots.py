"""Figures of ``rovapp report table2 --plot``: confusion matrix (paper Fig. 7) and bar charts."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from rovapp.classifier.evaluation import Row

__all__ = ["plot_bars", "plot_confusion"]


def _pyplot() -> Any:
    # Agg: no display on the vehicle or in CI; imported late because matplotlib is slow to load
    # and only `--plot` needs it.
    import matplotlib as mpl  # noqa: PLC0415

    mpl.use("Agg")
    import matplotlib.pyplot as plt  # noqa: PLC0415

    return plt


def plot_confusion(
    path: Path,
    y_true: NDArray[np.int64],
    y_pred: NDArray[np.int64],
    *,
    labels: Sequence[str] = ("wall", "corner"),
    title: str = "",
) -> None:
    """Row-normalised confusion matrix (true class per row) as a PNG."""
    plt = _pyplot()
    k = len(labels)
    cm = np.zeros((k, k))
    for t, p in zip(y_true, y_pred, strict=True):
        cm[int(t), int(p)] += 1
    norm = cm / np.maximum(cm.sum(axis=1, keepdims=True), 1)
    fig, ax = plt.subplots(figsize=(4, 3.6))
    ax.imshow(norm, cmap="Blues", vmin=0, vmax=1)
    for i in range(k):
        for j in range(k):
            ax.text(
                j,
                i,
                f"{norm[i, j]:.2f}\n({int(cm[i, j])})",
                ha="center",
                va="center",
                color="white" if norm[i, j] > 0.5 else "black",
            )
    ax.set_xticks(range(k), labels)
    ax.set_yticks(range(k), labels)
    ax.set_xlabel("predicted")
    ax.set_ylabel("true")
    ax.set_title(title)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def plot_bars(path: Path, rows: Sequence[Row]) -> None:
    """Test accuracy (± std) and training time per model, side by side, as a PNG."""
    plt = _pyplot()
    names = [r.model for r in rows]
    x = np.arange(len(rows))
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(9, 3.4))
    a1.bar(x, [r.test_acc for r in rows], yerr=[r.test_acc_std for r in rows], color="tab:blue")
    a1.set_xticks(x, names, rotation=30, ha="right")
    a1.set_ylabel("test accuracy")
    a1.set_ylim(max(0.0, min(r.test_acc for r in rows) - 0.1), 1.0)
    a2.bar(x, [r.train_time_s * 1e3 for r in rows], color="tab:orange")
    a2.set_xticks(x, names, rotation=30, ha="right")
    a2.set_ylabel("training time per fold (ms)")
    a2.set_yscale("log")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
