"""The sonar wall/corner data set: CSV schema, atomic writer and validating loader.

One record is one sonar sweep: the ranges (metres) at the configured beam angles, the class
label (0 wall, 1 corner), the depth (metres, positive down) and optional provenance columns
(the simulator writes ``x_m, y_m, yaw_deg, t_s, source``). Run metadata (seed, noise, geometry,
version, command) goes to a JSON sidecar ``<stem>.meta.json`` next to the CSV. The schema is
documented in ``docs/dataset.md``.
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import math
import os
import re
import tempfile
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from rovapp.errors import UsageError

__all__ = [
    "ANGLES_DEG",
    "DEPTH_COLUMN",
    "LABEL_COLUMN",
    "MAX_RANGE_M",
    "MIN_RANGE_M",
    "SonarDataset",
    "feature_name",
    "load_sonar_csv",
    "metadata_path",
    "write_sonar_csv",
]

#: Beam angles of the paper's five-angle scanning sector (degrees, sonar frame).
ANGLES_DEG: tuple[float, ...] = (180.0, 172.0, 164.0, 156.0, 148.0)
#: Column holding the class label: 0 wall, 1 corner.
LABEL_COLUMN = "label"
#: Column holding the vehicle depth in metres (positive down).
DEPTH_COLUMN = "depth_m"
#: Plausible range window of the sonar in metres; anything outside is a unit or sensor error
#: (a range in millimetres or centimetres lands far above 50).
MIN_RANGE_M = 0.05
MAX_RANGE_M = 50.0

_FEATURE_RE = re.compile(r"^range_(?P<angle>-?[0-9]+(?:\.[0-9]+)?)_m$")


def feature_name(angle_deg: float) -> str:
    """Name of the CSV column holding the range at one beam angle.

    Args:
        angle_deg: beam angle in degrees.

    Returns:
        ``"range_<angle>_m"`` with the angle formatted with ``:g`` (``180.0`` → ``range_180_m``).
    """
    return f"range_{float(angle_deg):g}_m"


def metadata_path(path: Path) -> Path:
    """Path of the metadata sidecar of a data-set CSV (``sonar.csv`` → ``sonar.meta.json``)."""
    return path.with_name(f"{path.stem}.meta.json")


@dataclass(frozen=True)
class SonarDataset:
    """A validated sonar data set as loaded from CSV.

    Attributes:
        X: ranges, shape (n, k), float64, metres; column j is the beam at ``angles_deg[j]``.
        y: labels, shape (n,), int64, 0 wall and 1 corner.
        depth_m: depth of each record, shape (n,), float64, metres.
        angles_deg: beam angle of each feature column.
        feature_names: CSV column name of each feature column.
        provenance: extra columns in file order; numeric columns as float64, others as str.
        metadata: contents of the ``.meta.json`` sidecar, empty when there is none.
        source_hash: sha256 hex digest of the CSV bytes (recorded in trained model files).
    """

    X: NDArray[np.float64]
    y: NDArray[np.int64]
    depth_m: NDArray[np.float64]
    angles_deg: tuple[float, ...]
    feature_names: tuple[str, ...]
    provenance: dict[str, np.ndarray] = field(default_factory=dict)
    metadata: dict[str, object] = field(default_factory=dict)
    source_hash: str = ""

    @property
    def n_samples(self) -> int:
        """Number of records."""
        return int(self.X.shape[0])


def _atomic_write_bytes(path: Path, data: bytes) -> None:
    # A reader (or a crash) must never see half a file: write a sibling temp file, then rename.
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _cell(value: object) -> str:
    if isinstance(value, float | np.floating):
        # repr is the shortest text that round-trips the float exactly.
        return repr(float(value))
    if isinstance(value, np.integer):
        return str(int(value))
    return str(value)


def write_sonar_csv(
    path: Path,
    ranges_m: np.ndarray,
    labels: np.ndarray,
    depth_m: np.ndarray,
    *,
    angles_deg: Sequence[float] = ANGLES_DEG,
    provenance: Mapping[str, Sequence[object] | np.ndarray] | None = None,
    metadata: Mapping[str, object] | None = None,
) -> None:
    """Write a sonar data set as CSV (and its metadata sidecar), atomically.

    Columns, in order: ``range_<a>_m`` for each angle, ``label``, ``depth_m``, then the
    provenance columns in the given order.

    Args:
        path: destination CSV file; its directory must exist.
        ranges_m: ranges in metres, shape (n, len(angles_deg)).
        labels: class labels, shape (n,), 0 wall or 1 corner.
        depth_m: depth in metres, shape (n,).
        angles_deg: beam angle of each column of ``ranges_m``.
        provenance: extra per-record columns (e.g. ``x_m, y_m, yaw_deg, t_s, source``), each of
            length n.
        metadata: JSON-serialisable run description written to ``<stem>.meta.json``.

    Raises:
        UsageError: inconsistent shapes, bad labels, non-finite values or clashing column names.
    """
    path = Path(path)
    angles = tuple(float(a) for a in angles_deg)
    ranges = np.asarray(ranges_m, dtype=np.float64)
    if ranges.ndim != 2 or ranges.shape[1] != len(angles):
        raise UsageError(f"{path}: ranges_m must have shape (n, {len(angles)}), got {ranges.shape}")
    n = ranges.shape[0]
    lab = np.asarray(labels)
    dep = np.asarray(depth_m, dtype=np.float64)
    if lab.shape != (n,) or dep.shape != (n,):
        raise UsageError(
            f"{path}: labels and depth_m must have shape ({n},), got {lab.shape} and {dep.shape}"
        )
    if not np.all(np.isin(lab, (0, 1))):
        raise UsageError(f"{path}: labels must be 0 (wall) or 1 (corner)")
    if not (np.all(np.isfinite(ranges)) and np.all(np.isfinite(dep))):
        raise UsageError(f"{path}: ranges_m and depth_m must be finite")
    names = [feature_name(a) for a in angles]
    if len(set(names)) != len(names):
        raise UsageError(f"{path}: duplicate beam angles {angles}")
    columns: list[tuple[str, Sequence[object] | np.ndarray]] = []
    for key, values in (provenance or {}).items():
        if key in (*names, LABEL_COLUMN, DEPTH_COLUMN) or key in dict(columns):
            raise UsageError(f"{path}: provenance column {key!r} clashes with another column")
        if len(values) != n:
            raise UsageError(f"{path}: provenance column {key!r} has {len(values)} values, not {n}")
        columns.append((key, values))

    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow([*names, LABEL_COLUMN, DEPTH_COLUMN, *(k for k, _ in columns)])
    for i in range(n):
        writer.writerow(
            [
                *(_cell(v) for v in ranges[i]),
                str(int(lab[i])),
                _cell(dep[i]),
                *(_cell(vals[i]) for _, vals in columns),
            ]
        )
    if metadata is not None:
        meta_text = json.dumps(dict(metadata), indent=2, sort_keys=True, default=str) + "\n"
        _atomic_write_bytes(metadata_path(path), meta_text.encode("utf-8"))
    _atomic_write_bytes(path, buf.getvalue().encode("utf-8"))


def _parse_header(path: Path, header: list[str]) -> tuple[tuple[float, ...], list[str]]:
    angles: list[float] = []
    idx = 0
    while idx < len(header) and (m := _FEATURE_RE.match(header[idx])):
        angles.append(float(m.group("angle")))
        idx += 1
    if not angles:
        raise UsageError(
            f"{path}: line 1, column 1: expected range columns like {feature_name(180.0)!r}, "
            f"got {header[0] if header else ''!r}"
        )
    expected = [LABEL_COLUMN, DEPTH_COLUMN]
    for offset, want in enumerate(expected):
        col = idx + offset
        got = header[col] if col < len(header) else "<missing>"
        if got != want:
            raise UsageError(f"{path}: line 1, column {col + 1}: expected {want!r}, got {got!r}")
    extra = header[idx + 2 :]
    seen = set(header[: idx + 2])
    for j, name in enumerate(extra):
        if not name or name in seen:
            raise UsageError(
                f"{path}: line 1, column {idx + 3 + j}: empty or duplicate column name {name!r}"
            )
        seen.add(name)
    return tuple(angles), extra


def _float_cell(path: Path, line: int, name: str, text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise UsageError(f"{path}: line {line}, column {name!r}: not a number: {text!r}") from None
    if not math.isfinite(value):
        raise UsageError(f"{path}: line {line}, column {name!r}: not finite: {text!r}")
    return value


def _provenance_column(values: list[str]) -> np.ndarray:
    try:
        return np.array([float(v) for v in values], dtype=np.float64)
    except ValueError:
        return np.array(values, dtype=np.str_)


def load_sonar_csv(path: Path) -> SonarDataset:
    """Load and validate a sonar data-set CSV (and its ``.meta.json`` sidecar if present).

    Args:
        path: the CSV file.

    Returns:
        The validated data set.

    Raises:
        UsageError: unreadable file, bad header, wrong number of cells, a value that is not a
            finite number, a range outside 0.05..50 m (wrong units), a label not in {0, 1}, no
            records, or an unreadable sidecar; the message names the file, line and column.
    """
    path = Path(path)
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise UsageError(f"{path}: cannot read data set: {exc.strerror or exc}") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise UsageError(f"{path}: not UTF-8 text (byte {exc.start})") from None
    rows = list(csv.reader(io.StringIO(text)))
    if not rows:
        raise UsageError(f"{path}: empty file, expected a header line")
    angles, extra = _parse_header(path, rows[0])
    k = len(angles)
    names = tuple(rows[0][:k])
    width = k + 2 + len(extra)
    data_rows = [(i + 2, r) for i, r in enumerate(rows[1:]) if r]  # tolerate blank lines
    if not data_rows:
        raise UsageError(f"{path}: no records after the header")

    X = np.empty((len(data_rows), k), dtype=np.float64)
    y = np.empty(len(data_rows), dtype=np.int64)
    depth = np.empty(len(data_rows), dtype=np.float64)
    prov: list[list[str]] = [[] for _ in extra]
    for r, (line, row) in enumerate(data_rows):
        if len(row) != width:
            raise UsageError(f"{path}: line {line}: expected {width} cells, got {len(row)}")
        for j in range(k):
            value = _float_cell(path, line, names[j], row[j])
            if not MIN_RANGE_M <= value <= MAX_RANGE_M:
                raise UsageError(
                    f"{path}: line {line}, column {names[j]!r}: range {value} m outside the "
                    f"plausible {MIN_RANGE_M}..{MAX_RANGE_M} m (are the units metres?)"
                )
            X[r, j] = value
        label = row[k].strip()
        if label not in ("0", "1"):
            raise UsageError(
                f"{path}: line {line}, column {LABEL_COLUMN!r}: label must be 0 (wall) or "
                f"1 (corner), got {label!r}"
            )
        y[r] = int(label)
        depth[r] = _float_cell(path, line, DEPTH_COLUMN, row[k + 1])
        for j in range(len(extra)):
            prov[j].append(row[k + 2 + j])

    metadata: dict[str, object] = {}
    meta_file = metadata_path(path)
    if meta_file.exists():
        try:
            loaded = json.loads(meta_file.read_text(encoding="utf-8"))
        except (OSError, ValueError) as exc:
            raise UsageError(f"{meta_file}: unreadable metadata sidecar: {exc}") from None
        if not isinstance(loaded, dict):
            raise UsageError(f"{meta_file}: metadata sidecar must hold a JSON object")
        metadata = loaded

    return SonarDataset(
        X=X,
        y=y,
        depth_m=depth,
        angles_deg=angles,
        feature_names=names,
        provenance={name: _provenance_column(vals) for name, vals in zip(extra, prov, strict=True)},
        metadata=metadata,
        source_hash=hashlib.sha256(raw).hexdigest(),
    )
