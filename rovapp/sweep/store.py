"""A sweep's output directory: one JSON file per run, and the table built from them.

Layout of ``DIR``::

    runs/<cell_id>.json      one run: parameters, status, error, summary, trace digest
    results.parquet          one row per run (results.csv where pyarrow is not installed)
    spec.toml                the spec the sweep ran (a copy, for the record)

A run's file is written whole (to a temporary name, then renamed), so after a crash or Ctrl-C
every file there is a finished run: a rerun skips the cells whose file says ``ok``.
"""

from __future__ import annotations

import csv
import json
import os
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import asdict
from pathlib import Path
from typing import Any, Literal

from rovapp.errors import UsageError
from rovapp.sweep.metrics import METRICS, flatten
from rovapp.sweep.runner import CellResult

__all__ = [
    "done_ids",
    "parameter_columns",
    "read_result",
    "read_table",
    "table_path",
    "write_result",
    "write_table",
]

#: Columns every table starts with, before the parameters.
_HEAD = ("cell_id", "status", "error", "trace_sha256")


def _runs(out: Path) -> Path:
    return out / "runs"


def write_result(out: Path, result: CellResult) -> Path:
    """Write one run's file atomically."""
    runs = _runs(out)
    runs.mkdir(parents=True, exist_ok=True)
    path = runs / f"{result.cell_id}.json"
    tmp = path.with_suffix(".json.tmp")
    record = asdict(result) | {"params": dict(result.params)}
    tmp.write_text(json.dumps(record, indent=1, default=repr) + "\n", encoding="utf-8")
    os.replace(tmp, path)
    return path


def read_result(path: Path) -> CellResult | None:
    """One run's file, or None if it cannot be read (it is then run again)."""
    try:
        record = json.loads(path.read_text(encoding="utf-8"))
        return CellResult(**record)
    except (OSError, ValueError, TypeError):
        return None


def done_ids(out: Path) -> set[str]:
    """The cells with a finished, successful run (failed ones are tried again)."""
    done = set()
    for path in _runs(out).glob("*.json") if _runs(out).is_dir() else ():
        result = read_result(path)
        if result is not None and result.status == "ok":
            done.add(result.cell_id)
    return done


def _row(result: CellResult, metrics: Sequence[str]) -> dict[str, Any]:
    row: dict[str, Any] = {
        "cell_id": result.cell_id,
        "status": result.status,
        "error": result.error,
        "trace_sha256": result.trace_sha256,
    }
    row |= dict(result.params)
    flat = flatten(result.summary) if result.summary is not None else {}
    row |= {m: flat.get(m) for m in metrics}
    return row


def table_path(out: Path) -> Path:
    """The table of ``out`` (Parquet if there is one, else CSV)."""
    parquet = out / "results.parquet"
    return parquet if parquet.exists() else out / "results.csv"


def write_table(
    out: Path,
    cell_ids: Iterable[str],
    metrics: Sequence[str] = (),
    fmt: Literal["auto", "csv"] = "auto",
) -> Path:
    """Build the table of the given cells from their run files; returns its path.

    Parquet (pyarrow) when installed and ``fmt`` is ``auto``, else CSV; cells without a run
    file are left out.
    """
    keep = tuple(metrics) or METRICS
    rows = []
    for cell_id in cell_ids:
        result = read_result(_runs(out) / f"{cell_id}.json")
        if result is not None:
            rows.append(_row(result, keep))
    try:
        if fmt == "csv":
            raise ModuleNotFoundError("CSV asked for")  # the same path as without pyarrow
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ModuleNotFoundError:
        path = out / "results.csv"
        columns = list(dict.fromkeys(k for row in rows for k in row))
        with path.open("w", newline="", encoding="utf-8") as f:
            writer = csv.DictWriter(f, fieldnames=columns)
            writer.writeheader()
            writer.writerows(rows)
        (out / "results.parquet").unlink(missing_ok=True)
        return path
    path = out / "results.parquet"
    pq.write_table(pa.Table.from_pylist(rows), path)
    (out / "results.csv").unlink(missing_ok=True)
    return path


def _from_csv(text: str) -> Any:
    # CSV has no types: give back what the Parquet table would hold
    if text == "":
        return None
    if text in ("True", "False"):
        return text == "True"
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return text


def read_table(out: Path) -> list[dict[str, Any]]:
    """The rows of ``out``'s table.

    Raises:
        UsageError: there is no table in ``out``.
    """
    path = table_path(out)
    if not path.exists():
        raise UsageError(f"{out}: no results.parquet or results.csv (not a sweep directory?)")
    if path.suffix == ".parquet":
        try:
            import pyarrow.parquet as pq
        except ModuleNotFoundError:
            raise UsageError(
                f"{path}: reading Parquet needs pyarrow: pip install pyarrow"
            ) from None
        rows: list[dict[str, Any]] = pq.read_table(path).to_pylist()
        return rows
    with path.open(newline="", encoding="utf-8") as f:
        return [{k: _from_csv(v) for k, v in row.items()} for row in csv.DictReader(f)]


def parameter_columns(rows: Sequence[Mapping[str, Any]]) -> list[str]:
    """The parameter columns of a table, in table order (seed last)."""
    if not rows:
        return []
    known = set(_HEAD) | set(METRICS)
    return [k for k in rows[0] if k not in known]
