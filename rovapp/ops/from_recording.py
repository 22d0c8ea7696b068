"""``rovapp dataset from-recording``: labelled 5-range sonar records from a dive's recording.

The path from a real dive to a trained model, as in the paper: record the sonar while driving
past walls and into corners, mark the corner passages by time, extract the records, train.

Labels come from a time-range file, one range per line (``#`` starts a comment)::

    # start_s, end_s, label      seconds since the recording's first message; wall|corner|0|1
    12.0, 19.5, corner
    19.5, 40.0, wall

Scans outside every range are skipped (unlabelled), so a file may mark only what is certain.
Each :class:`~rovapp.messages.SonarScan` whose angles are the classifier's sector and whose
ranges are all finite becomes one record, with the latest depth reading before it; an optional
moving average over ``smooth`` consecutive scans is the low-pass filter of the paper's data set.
The CSV is the classifier's schema (``docs/dataset.md``), written by
:func:`rovapp.classifier.dataset.write_sonar_csv`.
"""

from __future__ import annotations

import argparse
import math
from collections import deque
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

from rovapp.errors import UsageError
from rovapp.messages import DepthReading, SonarScan, Topics
from rovapp.ops.replay import RecordedMessage

__all__ = [
    "LabelRange",
    "SonarRecords",
    "extract_records",
    "load_label_ranges",
    "register_from_recording",
    "run_from_recording",
]

_LABELS = {"wall": 0, "corner": 1, "0": 0, "1": 1}


@dataclass(frozen=True)
class LabelRange:
    """``label`` for scans with ``start_s <= t < end_s`` (seconds since the recording start)."""

    start_s: float
    end_s: float
    label: int


def load_label_ranges(path: Path) -> list[LabelRange]:
    """Read a time-range label file.

    Raises:
        UsageError: a line is malformed (the message names file and line).
    """
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise UsageError(f"{path}: cannot read labels: {exc.strerror}") from None
    out = []
    for number, raw in enumerate(text.splitlines(), start=1):
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        cells = [c.strip() for c in line.split(",")]
        where = f"{path}:{number}"
        if len(cells) != 3:
            raise UsageError(f"{where}: expected `start_s, end_s, label`, got {raw.strip()!r}")
        try:
            start, end = float(cells[0]), float(cells[1])
        except ValueError:
            raise UsageError(f"{where}: start and end must be numbers of seconds") from None
        if not (math.isfinite(start) and math.isfinite(end) and start < end):
            raise UsageError(f"{where}: need finite start < end, got {start} and {end}")
        label = _LABELS.get(cells[2].lower())
        if label is None:
            raise UsageError(f"{where}: label must be wall, corner, 0 or 1, got {cells[2]!r}")
        out.append(LabelRange(start, end, label))
    if not out:
        raise UsageError(f"{path}: no label ranges")
    return out


@dataclass(frozen=True)
class SonarRecords:
    """Extracted records, ready for ``write_sonar_csv``."""

    ranges_m: list[tuple[float, ...]]
    labels: list[int]
    depth_m: list[float]
    t_s: list[float]
    skipped_unlabelled: int
    skipped_invalid: int


def _label_at(t: float, ranges: Sequence[LabelRange]) -> int | None:
    for r in ranges:
        if r.start_s <= t < r.end_s:
            return r.label
    return None


def extract_records(
    messages: Iterable[RecordedMessage],
    labels: Sequence[LabelRange],
    angles_deg: Sequence[float],
    smooth: int = 1,
) -> SonarRecords:
    """Labelled records from the sonar scans of a recording (see the module docstring)."""
    if smooth < 1:
        raise UsageError(f"smooth must be >= 1, got {smooth}")
    wanted = tuple(float(a) for a in angles_deg)
    window: deque[tuple[float, ...]] = deque(maxlen=smooth)
    depth: DepthReading | None = None
    start: float | None = None
    out = SonarRecords([], [], [], [], 0, 0)
    skipped_unlabelled = skipped_invalid = 0
    for item in messages:
        start = item.time if start is None else start
        if item.topic is Topics.DEPTH:
            depth = item.message
            continue
        if item.topic is not Topics.SONAR:
            continue
        scan: SonarScan = item.message
        try:
            index = [scan.angles_deg.index(a) for a in wanted]
        except ValueError:
            skipped_invalid += 1
            continue
        ranges = tuple(scan.ranges_m[i] for i in index)
        if depth is None or not all(math.isfinite(r) and r > 0 for r in ranges):
            skipped_invalid += 1
            window.clear()  # a gap breaks the filter's history
            continue
        window.append(ranges)
        label = _label_at(item.time - start, labels)
        if label is None:
            skipped_unlabelled += 1
            continue
        if len(window) < smooth:
            continue
        mean = tuple(sum(col) / len(window) for col in zip(*window, strict=True))
        out.ranges_m.append(mean)
        out.labels.append(label)
        out.depth_m.append(depth.depth_m)
        out.t_s.append(item.time - start)
    return SonarRecords(
        out.ranges_m, out.labels, out.depth_m, out.t_s, skipped_unlabelled, skipped_invalid
    )


def register_from_recording(
    actions: argparse._SubParsersAction[argparse.ArgumentParser],
) -> None:
    """Add ``from-recording`` to the ``dataset`` command's actions."""
    parser = actions.add_parser(
        "from-recording",
        help="extract labelled 5-range sonar records from MCAP recordings",
        description=__doc__.split("\n\n")[0] if __doc__ else None,
    )
    parser.add_argument("recordings", nargs="+", type=Path, metavar="FILE", help="MCAP segments")
    parser.add_argument(
        "--labels", required=True, type=Path, metavar="FILE", help="time-range label file"
    )
    parser.add_argument("--out", required=True, type=Path, metavar="FILE", help="CSV to write")
    parser.add_argument(
        "--smooth", type=int, default=1, metavar="N", help="moving average over N scans"
    )
    parser.set_defaults(handler=run_from_recording)


def run_from_recording(args: argparse.Namespace) -> int:
    """Handler of ``rovapp dataset from-recording``."""
    import numpy as np  # noqa: PLC0415 - the CSV writer's dependency, only here

    from rovapp import __version__  # noqa: PLC0415
    from rovapp.classifier.dataset import ANGLES_DEG, write_sonar_csv  # noqa: PLC0415
    from rovapp.ops.replay import read_recording  # noqa: PLC0415

    for path in args.recordings:
        if not path.is_file():
            raise UsageError(f"{path}: no such recording")
    if not args.out.parent.is_dir():
        raise UsageError(f"{args.out}: directory {args.out.parent} does not exist")
    labels = load_label_ranges(args.labels)
    records = extract_records(read_recording(args.recordings), labels, ANGLES_DEG, args.smooth)
    if not records.labels:
        raise UsageError("no labelled sonar scans in the recording (check the label times)")
    n = len(records.labels)
    write_sonar_csv(
        args.out,
        np.array(records.ranges_m),
        np.array(records.labels),
        np.array(records.depth_m),
        angles_deg=ANGLES_DEG,
        provenance={"t_s": records.t_s, "source": ["recording"] * n},
        metadata={
            "source": "rovapp dataset from-recording",
            "version": __version__,
            "recordings": [str(p) for p in args.recordings],
            "labels": str(args.labels),
            "smooth": args.smooth,
        },
    )
    corners = sum(records.labels)
    print(
        f"{args.out}: {n} records ({n - corners} wall, {corners} corner); skipped "
        f"{records.skipped_unlabelled} unlabelled, {records.skipped_invalid} invalid scans"
    )
    return 0
