"""``rovapp dataset from-recording``: labelled 5-range sonar records from a dive's recording.

The path from a real dive to a trained model, as in the paper: record the sonar while driving
past walls and into corners, label the scans, extract the records, train.

Labels come from one of two sources (``--labels``):

* ``--labels ground-truth``: the simulator's own truth, recorded with the dive when it ran
  against ``rovapp sim`` or in the lockstep demo (topic ``sim.truth``, the emulated ArduSub's
  DEBUG_VECT ``GT_WALL``; a real ArduSub never sends it). Each scan takes the label of the latest
  truth stamped at or before it, if that is at most ``--max-gap`` seconds older (default
  0.25 s: the truth comes at 10 Hz, so one lost message is tolerated); scans without such a
  truth are skipped and counted. It is the same label ``rovapp dataset generate`` uses: corner
  when the most forward beam's centre ray meets the next wall.
* ``--labels FILE``: a time-range file (for a real dive), one range per line (``#`` starts a
  comment); a file literally named ``ground-truth`` is given as ``./ground-truth``::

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
from rovapp.messages import DepthReading, SimTruth, SonarScan, Topics
from rovapp.ops.replay import RecordedMessage

__all__ = [
    "DEFAULT_MAX_GAP_S",
    "GROUND_TRUTH",
    "LabelRange",
    "SonarRecords",
    "TruthLabels",
    "extract_records",
    "load_label_ranges",
    "register_from_recording",
    "run_from_recording",
]

_LABELS = {"wall": 0, "corner": 1, "0": 0, "1": 1}
#: ``--labels`` value that selects the recorded simulator ground truth instead of a file.
GROUND_TRUTH = "ground-truth"
#: Oldest truth (s before the scan) that may label a scan: 2.5 periods of the 10 Hz GT_WALL.
DEFAULT_MAX_GAP_S = 0.25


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


class TruthLabels:
    """Labels from the recorded simulator ground truth (``Topics.GROUND_TRUTH``).

    Feed it every recorded message in order (:meth:`observe`); :meth:`label` then answers for a
    scan with the label of the latest truth stamped at or before the scan's stamp, or ``None``
    when that truth is older than ``max_gap_s`` (or there is none yet).
    """

    def __init__(self, max_gap_s: float = DEFAULT_MAX_GAP_S) -> None:
        if not (math.isfinite(max_gap_s) and max_gap_s > 0):
            raise UsageError(f"--max-gap must be a positive number of seconds, got {max_gap_s}")
        self.max_gap_s = max_gap_s
        self.seen = 0  # truth messages observed; 0 after a whole file: it has no ground truth
        # A scan is stamped at its last echo, before it is recorded, so a truth recorded just
        # before it may be stamped just after it: keep a few and look back by stamp.
        self._recent: deque[SimTruth] = deque(maxlen=32)

    def observe(self, item: RecordedMessage) -> None:
        """Take note of a truth message (others are ignored)."""
        if item.topic is Topics.GROUND_TRUTH:
            self.seen += 1
            self._recent.append(item.message)

    def label(self, stamp: float) -> int | None:
        """The label at clock time ``stamp`` (see the class docstring)."""
        for truth in reversed(self._recent):
            if truth.stamp <= stamp:
                return truth.label if stamp - truth.stamp <= self.max_gap_s else None
        return None


@dataclass(frozen=True)
class SonarRecords:
    """Extracted records, ready for ``write_sonar_csv``.

    ``skipped_unlabelled`` counts valid scans without a label: outside every time range, or
    without a ground truth within the allowed gap.
    """

    ranges_m: list[tuple[float, ...]]
    labels: list[int]
    depth_m: list[float]
    t_s: list[float]
    skipped_unlabelled: int
    skipped_invalid: int
    truth_seen: int = 0


def _label_at(t: float, ranges: Sequence[LabelRange]) -> int | None:
    for r in ranges:
        if r.start_s <= t < r.end_s:
            return r.label
    return None


def extract_records(
    messages: Iterable[RecordedMessage],
    labels: Sequence[LabelRange] | TruthLabels,
    angles_deg: Sequence[float],
    smooth: int = 1,
) -> SonarRecords:
    """Labelled records from the sonar scans of a recording (see the module docstring).

    ``labels`` is a time-range list (times since the recording's first message) or a
    :class:`TruthLabels` (scan stamps against recorded truth stamps).
    """
    if smooth < 1:
        raise UsageError(f"smooth must be >= 1, got {smooth}")
    wanted = tuple(float(a) for a in angles_deg)
    window: deque[tuple[float, ...]] = deque(maxlen=smooth)
    depth: DepthReading | None = None
    start: float | None = None
    out = SonarRecords([], [], [], [], 0, 0)
    skipped_unlabelled = skipped_invalid = 0
    truth = labels if isinstance(labels, TruthLabels) else None
    for item in messages:
        start = item.time if start is None else start
        if truth is not None:
            truth.observe(item)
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
        if truth is not None:
            label = truth.label(scan.stamp)
        else:
            assert not isinstance(labels, TruthLabels)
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
        out.ranges_m,
        out.labels,
        out.depth_m,
        out.t_s,
        skipped_unlabelled,
        skipped_invalid,
        truth.seen if truth is not None else 0,
    )


def register_from_recording(
    actions: argparse._SubParsersAction[argparse.ArgumentParser],
) -> None:
    """Add ``from-recording`` to the ``dataset`` command's actions."""
    parser = actions.add_parser(
        "from-recording",
        help="extract labelled 5-range sonar records from MCAP recordings",
        description="Extract the classifier's 5-range sonar records (CSV + .meta.json, the "
        "schema of `dataset generate`) from MCAP recordings of a dive. Labels: "
        f"`--labels {GROUND_TRUTH}` takes the simulator's ground truth recorded with the dive "
        "(topic sim.truth, only when it ran against `rovapp sim` or the lockstep demo): each "
        "scan gets the label of the latest truth at most --max-gap seconds before it, scans "
        "without one are skipped and counted; `--labels FILE` reads a time-range file, one "
        "`start_s, end_s, wall|corner` per line, seconds since the recording's first message "
        "(docs/dataset.md). Exit 2 when the labels are missing or malformed.",
    )
    parser.add_argument("recordings", nargs="+", type=Path, metavar="FILE", help="MCAP segments")
    parser.add_argument(
        "--labels",
        required=True,
        metavar="SOURCE",
        help=f"`{GROUND_TRUTH}` (recorded simulator truth) or a time-range label FILE",
    )
    parser.add_argument(
        "--max-gap",
        type=float,
        default=DEFAULT_MAX_GAP_S,
        metavar="S",
        help="with ground truth: the oldest truth that labels a scan, seconds before it "
        f"(default {DEFAULT_MAX_GAP_S})",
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
    use_truth = str(args.labels) == GROUND_TRUTH
    max_gap = getattr(args, "max_gap", DEFAULT_MAX_GAP_S)
    labels: list[LabelRange] | TruthLabels = (
        TruthLabels(max_gap) if use_truth else load_label_ranges(Path(args.labels))
    )
    records = extract_records(read_recording(args.recordings), labels, ANGLES_DEG, args.smooth)
    if use_truth and records.truth_seen == 0:
        raise UsageError(
            f"{', '.join(map(str, args.recordings))}: no ground truth recorded (topic "
            f"{Topics.GROUND_TRUTH.name}); it exists only for dives in the simulator, recorded "
            f"with [ops.recording] topics matching it; for a real dive use --labels FILE"
        )
    if not records.labels:
        hint = f"no truth within --max-gap {max_gap} s" if use_truth else "check the label times"
        raise UsageError(f"no labelled sonar scans in the recording ({hint})")
    n = len(records.labels)
    source = "recording+truth" if use_truth else "recording"
    write_sonar_csv(
        args.out,
        np.array(records.ranges_m),
        np.array(records.labels),
        np.array(records.depth_m),
        angles_deg=ANGLES_DEG,
        provenance={"t_s": records.t_s, "source": [source] * n},
        metadata={
            "source": "rovapp dataset from-recording",
            "version": __version__,
            "recordings": [str(p) for p in args.recordings],
            "labels": str(args.labels),
            **({"max_gap_s": max_gap, "truth_messages": records.truth_seen} if use_truth else {}),
            "smooth": args.smooth,
            "skipped_unlabelled": records.skipped_unlabelled,
            "skipped_invalid": records.skipped_invalid,
        },
    )
    corners = sum(records.labels)
    unlabelled = f"without truth within {max_gap} s" if use_truth else "unlabelled"
    print(
        f"{args.out}: {n} records ({n - corners} wall, {corners} corner); skipped "
        f"{records.skipped_unlabelled} {unlabelled}, {records.skipped_invalid} invalid scans"
    )
    return 0
