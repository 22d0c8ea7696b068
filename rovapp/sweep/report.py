"""``rovapp sweep report DIR``: per-cell means with 95 % t intervals, success rates, plots.

A *cell* of the report is one combination of the parameters but the seed; its runs are the
seeds. Means are over the runs that have the figure (an RMSE is None when a run never settled:
``n`` says how many counted), with two-sided 95 % Student-t intervals (n − 1 degrees of freedom,
none for n < 2). The success rate (every planned circuit, no collision; a failed run counts as
no success) has a 95 % Wilson score interval.
"""

from __future__ import annotations

import csv
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from rovapp.sweep.metrics import METRICS
from rovapp.sweep.stats import Mean, Rate, mean_ci, wilson
from rovapp.sweep.store import parameter_columns, read_table

__all__ = ["REPORTED", "cell_stats", "write_report"]

#: The summary metrics the report and its plots show (the table keeps them all).
REPORTED: tuple[str, ...] = tuple(
    m
    for m in METRICS
    if m not in {"success", "circuits_planned", "exit_reason", "sim_time_s", "real_time_factor"}
    and not m.startswith(("start_", "confusion_"))
)
#: Parameters a plot draws one line per value of, the first present with several values.
_HUES = ("arm", "controller")

Row = Mapping[str, Any]


def _groups(rows: Sequence[Row], keys: Sequence[str]) -> dict[tuple[Any, ...], list[Row]]:
    groups: dict[tuple[Any, ...], list[Row]] = {}
    for row in rows:
        groups.setdefault(tuple(row[k] for k in keys), []).append(row)
    return groups


def _rate(rows: Sequence[Row]) -> Rate:
    return wilson(sum(bool(r.get("success")) for r in rows), len(rows))


def _means(rows: Sequence[Row], metrics: Sequence[str]) -> dict[str, Mean]:
    ok = [r for r in rows if r["status"] == "ok"]
    return {m: mean_ci([r.get(m) for r in ok]) for m in metrics}


def cell_stats(rows: Sequence[Row], metrics: Sequence[str] = ()) -> list[dict[str, Any]]:
    """One flat record per cell: its parameters, runs, failures, success rate, metric means."""
    params = [p for p in parameter_columns(rows) if p != "seed"]
    metrics = list(metrics) or [m for m in REPORTED if rows and m in rows[0]]
    out = []
    for key, group in _groups(rows, params).items():
        rate = _rate(group)
        record: dict[str, Any] = dict(zip(params, key, strict=True))
        record |= {
            "runs": len(group),
            "failed": sum(r["status"] != "ok" for r in group),
            "success_rate": rate.rate,
            "success_low": rate.low,
            "success_high": rate.high,
        }
        for m, s in _means(group, metrics).items():
            record |= {f"{m}_mean": s.mean, f"{m}_low": s.low, f"{m}_high": s.high, f"{m}_n": s.n}
        out.append(record)
    return out


def _fmt(v: float | None, lo: float | None = None, hi: float | None = None) -> str:
    if v is None:
        return "n/a"
    text = f"{v:.4g}"
    return text if lo is None or hi is None else f"{text} [{lo:.4g}, {hi:.4g}]"


def _markdown(
    records: Sequence[Mapping[str, Any]], params: Sequence[str], metrics: Sequence[str]
) -> str:
    head = [*params, "runs", "failed", "success", *metrics]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in records:
        cells = [str(r[p]) for p in params] + [str(r["runs"]), str(r["failed"])]
        cells.append(_fmt(r["success_rate"], r["success_low"], r["success_high"]))
        cells += [_fmt(r[f"{m}_mean"], r[f"{m}_low"], r[f"{m}_high"]) for m in metrics]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _ordered(values: Sequence[Any]) -> list[Any]:
    distinct = list(dict.fromkeys(values))
    if all(isinstance(v, int | float) and not isinstance(v, bool) for v in distinct):
        return sorted(distinct)
    return distinct


def _estimate(rows: Sequence[Row], metric: str) -> tuple[float, float, float]:
    """Centre and the error bar's lengths below and above it (nan: no figure)."""
    if metric == "success":
        r = _rate(rows)
        centre, low, high = r.rate, r.low, r.high
    else:
        m = _means(rows, [metric])[metric]
        centre, low, high = m.mean, m.low, m.high
    if centre is None:
        return float("nan"), 0.0, 0.0
    # max(0, ...): a Wilson bound at 0 % or 100 % can miss the rate by a rounding error
    below = 0.0 if low is None else max(0.0, centre - low)
    above = 0.0 if high is None else max(0.0, high - centre)
    return centre, below, above


def _plot(rows: Sequence[Row], axis: str, metric: str, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    hues = [h for h in _HUES if h != axis and h in rows[0] and len({r[h] for r in rows}) > 1]
    hue = hues[0] if hues else None
    xs = _ordered([r[axis] for r in rows])
    fig, ax = plt.subplots(figsize=(5.5, 3.6))
    lines = _groups(rows, [hue]) if hue is not None else {(None,): list(rows)}
    for n, (label, group) in enumerate(lines.items()):
        by_x = _groups(group, [axis])
        est = [_estimate(by_x.get((x,), []), metric) for x in xs]
        # lines side by side, so their error bars do not hide each other
        pos = [i + 0.06 * (n - (len(lines) - 1) / 2) for i in range(len(xs))]
        ax.errorbar(
            pos,
            [e[0] for e in est],
            yerr=[[e[1] for e in est], [e[2] for e in est]],
            marker="o",
            capsize=3,
            label=None if hue is None else str(label[0]),
        )
    ax.set_xticks(range(len(xs)), [str(x) for x in xs])
    ax.set_xlabel(axis)
    ax.set_ylabel(metric + (" (rate)" if metric == "success" else ""))
    ax.set_title(f"{metric} vs {axis}: mean, 95 % CI", fontsize=9)
    if hue is not None:
        ax.legend(title=hue, fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def write_report(directory: Path) -> Path:
    """Write ``report.md``, ``cells.csv`` and ``plots/`` into ``directory``; returns report.md.

    Raises:
        UsageError: ``directory`` holds no sweep table.
    """
    rows = read_table(directory)
    # the axes that vary (a cell's other parameters are the same in every row)
    axes = [p for p in parameter_columns(rows) if p != "seed" and len({r[p] for r in rows}) > 1]
    fixed = {p: rows[0][p] for p in parameter_columns(rows) if p != "seed" and p not in axes}
    metrics = [m for m in REPORTED if rows and m in rows[0]]
    records = cell_stats(rows, metrics)
    with (directory / "cells.csv").open("w", newline="", encoding="utf-8") as f:
        writer = csv.DictWriter(f, fieldnames=list(records[0]) if records else ["runs"])
        writer.writeheader()
        writer.writerows(records)
    plots = directory / "plots"
    plots.mkdir(exist_ok=True)
    written = []
    for axis in axes:
        for metric in ["success", *metrics]:
            path = plots / f"{metric}__{axis.replace('.', '_')}.png"
            _plot(rows, axis, metric, path)
            written.append(path.name)
    seeds = sorted({r["seed"] for r in rows}) if rows and "seed" in rows[0] else []
    text = "\n".join(
        [
            f"# Sweep report: {directory.name}",
            "",
            f"{len(rows)} runs, {sum(r['status'] != 'ok' for r in rows)} failed; "
            f"{len(records)} cells of {len(seeds)} seeds each at most.",
            "",
            "Per cell (the parameters but the seed): mean over the runs that have the figure, "
            "with its two-sided 95 % Student-t interval [low, high] (none for fewer than 2 "
            "runs); success = every planned circuit and no collision, with its 95 % Wilson "
            "score interval (a failed run counts as no success). cells.csv has the same with "
            "each mean's n.",
            "",
            "Same in every run: "
            + (", ".join(f"{k} = {v}" for k, v in fixed.items()) or "nothing")
            + ".",
            "",
            _markdown(records, axes, metrics),
            "",
            f"Plots ({len(written)}, plots/): each metric against each axis with several "
            "values but the seed, the other axes pooled.",
            "",
        ]
    )
    report = directory / "report.md"
    report.write_text(text, encoding="utf-8")
    return report
