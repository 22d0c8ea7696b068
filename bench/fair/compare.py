"""The fair comparison's reading (issue 17): each tuned controller against the IT2 one, paired.

``rovapp sweep report bench/fair/out/eval`` gives every cell (arm x noise x direction) with its
own 95 % interval. Whether the IT2 controllers are *more robust* is a question about
differences, and the evaluation is paired: every arm flew the same seeds (start pose and sensor
noise) in both directions. So this script prints, from the same table:

1. per arm and noise level, both directions pooled (40 missions): success rate (Wilson 95 %)
   and each metric's mean with its Student-t 95 % interval;
2. per noise level, the paired difference IT2 minus each other arm (same seed, direction and
   noise), mean and t interval: below 0 IT2 is lower (better for every metric here but
   ``corner_recall``);
3. the degradation from the lowest to the highest noise level, paired the same way:
   (metric at x6 - at x1) of the other arm minus that of IT2; above 0 the other arm degrades
   more, i.e. IT2 is the more robust.

    .venv/bin/python bench/fair/compare.py [bench/fair/out/eval] [--reference it2-tuned]
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

from rovapp.errors import UsageError
from rovapp.sweep.stats import mean_ci, wilson
from rovapp.sweep.store import read_table

#: The metrics read (every one of the demo's summary that speaks to the paper's claim).
METRICS = (
    "collisions",
    "wall_distance_rmse_m",
    "depth_rmse_m",
    "heading_rmse_deg",
    "corner_recall",
    "corners_false",
)

Row = Mapping[str, Any]


def _fmt(mean: float | None, low: float | None, high: float | None, digits: int = 3) -> str:
    if mean is None:
        return "-"
    if low is None or high is None:
        return f"{mean:.{digits}f}"
    return f"{mean:.{digits}f} [{low:.{digits}f}, {high:.{digits}f}]"


def _value(row: Row, metric: str) -> float | None:
    v = row.get(metric)
    return None if row.get("status") != "ok" or v is None else float(v)


def pooled(rows: Sequence[Row], metrics: Sequence[str] = METRICS) -> list[dict[str, Any]]:
    """Per (arm, noise), both directions pooled: runs, success and each metric's mean/CI."""
    out = []
    for arm in dict.fromkeys(r["arm"] for r in rows):
        for noise in sorted({r["noise"] for r in rows}):
            group = [r for r in rows if r["arm"] == arm and r["noise"] == noise]
            rate = wilson(sum(bool(r.get("success")) for r in group), len(group))
            record: dict[str, Any] = {"arm": arm, "noise": noise, "runs": len(group)}
            record["success"] = _fmt(rate.rate, rate.low, rate.high, 2)
            for m in metrics:
                s = mean_ci([_value(r, m) for r in group])
                record[m] = _fmt(s.mean, s.low, s.high)
            out.append(record)
    return out


def _key(row: Row) -> tuple[Any, ...]:
    return (row["seed"], row["direction"], row["noise"])


def paired(
    rows: Sequence[Row], reference: str, other: str, metric: str, noise: float
) -> tuple[int, float | None, float | None, float | None]:
    """reference minus other over the (seed, direction) pairs at ``noise``: n, mean, low, high."""
    ref = {_key(r): _value(r, metric) for r in rows if r["arm"] == reference}
    oth = {_key(r): _value(r, metric) for r in rows if r["arm"] == other}
    diffs = [
        a - b
        for k, a in ref.items()
        if k[2] == noise and (b := oth.get(k)) is not None and a is not None
    ]
    s = mean_ci(diffs)
    return s.n, s.mean, s.low, s.high


def degradation(
    rows: Sequence[Row], reference: str, other: str, metric: str, low: float, high: float
) -> tuple[int, float | None, float | None, float | None]:
    """(other's rise from noise ``low`` to ``high``) minus the reference's, paired by seed."""
    table = {(r["arm"], *_key(r)): _value(r, metric) for r in rows}
    diffs = []
    for r in rows:
        if r["arm"] != reference or r["noise"] != low:
            continue
        seed, direction = r["seed"], r["direction"]
        got = [table.get((a, seed, direction, n)) for a in (other, reference) for n in (high, low)]
        if all(v is not None for v in got):
            o_hi, o_lo, r_hi, r_lo = (float(v) for v in got)  # type: ignore[arg-type]
            diffs.append((o_hi - o_lo) - (r_hi - r_lo))
    s = mean_ci(diffs)
    return s.n, s.mean, s.low, s.high


def _table(records: Iterable[Mapping[str, Any]]) -> str:
    records = list(records)
    head = list(records[0])
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    lines += ["| " + " | ".join(str(r[h]) for h in head) + " |" for r in records]
    return "\n".join(lines)


def report(rows: Sequence[Row], reference: str) -> str:
    """The three tables as markdown."""
    arms = [a for a in dict.fromkeys(r["arm"] for r in rows) if a != reference]
    noises = sorted({r["noise"] for r in rows})
    parts = [
        f"{len(rows)} missions, {sum(r['status'] != 'ok' for r in rows)} failed to run.",
        "",
        "**Per arm and noise level** (both directions pooled; mean [95 % CI]):",
        "",
        _table(pooled(rows)),
        "",
        f"**Paired differences, {reference} minus each arm** (same seed, direction, noise;"
        " below 0: the IT2 figure is lower):",
        "",
    ]
    diff_rows = []
    for other in arms:
        for noise in noises:
            record: dict[str, Any] = {"pair": f"{reference} - {other}", "noise": noise}
            for m in METRICS:
                n, mean, lo, hi = paired(rows, reference, other, m, noise)
                record[m] = _fmt(mean, lo, hi)
            record["pairs"] = n
            diff_rows.append(record)
    parts += [_table(diff_rows), ""]
    lo_n, hi_n = noises[0], noises[-1]
    parts += [
        f"**Degradation from noise x{lo_n:g} to x{hi_n:g}**, the other arm's rise minus"
        f" {reference}'s (paired by seed and direction; above 0: the other arm degrades more,"
        " IT2 is the more robust):",
        "",
    ]
    deg_rows = []
    for other in arms:
        record = {"arm": other}
        for m in METRICS:
            n, mean, lo, hi = degradation(rows, reference, other, m, lo_n, hi_n)
            record[m] = _fmt(mean, lo, hi)
        record["pairs"] = n
        deg_rows.append(record)
    parts += [_table(deg_rows), ""]
    return "\n".join(parts)


def main(argv: Sequence[str] | None = None) -> int:
    """Print the comparison of the sweep directory's table (default bench/fair/out/eval)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "directory", nargs="?", type=Path, default=Path(__file__).parent / "out/eval"
    )
    parser.add_argument(
        "--reference", default="it2-tuned", help="the arm the others are set against"
    )
    args = parser.parse_args(argv)
    try:
        rows = read_table(args.directory)
    except UsageError as exc:
        print(f"compare.py: error: {exc}", file=sys.stderr)
        return 2
    if not any(r["arm"] == args.reference for r in rows):
        print(f"compare.py: error: no arm {args.reference!r} in {args.directory}", file=sys.stderr)
        return 2
    print(report(rows, args.reference))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
