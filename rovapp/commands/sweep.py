"""``rovapp sweep``: many deterministic lockstep demo runs over the axes of a spec; their report."""

from __future__ import annotations

import argparse
import sys
from contextlib import closing
from pathlib import Path

from rovapp.errors import UsageError

__all__ = ["add_executor_arguments", "register"]


def add_executor_arguments(parser: argparse.ArgumentParser) -> None:
    """``--jobs``, ``--cluster``, ``--spec-set``, ``--out``, ``--no-progress`` (also tune's)."""
    parser.add_argument(
        "--out",
        type=Path,
        default=None,
        metavar="DIR",
        help="output directory (default: the spec's [sweep] out)",
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument(
        "--spec-set",
        dest="spec_sets",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="set one spec value over the file (repeatable), as --set does for configs: "
        "e.g. --spec-set sweep.max_sim_s=60 --spec-set tune.trials=2 for a pilot",
    )
    where = parser.add_mutually_exclusive_group()
    where.add_argument(
        "--jobs",
        "-j",
        type=int,
        default=None,
        metavar="N",
        help="runs at once in a local process pool (default: every core; 1: in this process)",
    )
    where.add_argument(
        "--cluster",
        metavar="ADDRESS",
        default=None,
        help="run on a running Dask distributed scheduler, e.g. tcp://10.0.0.5:8786 "
        "(its workers need the same rovapp installed; see docs/sweeps.md)",
    )


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the ``sweep`` command."""
    parser = sub.add_parser(
        "sweep",
        help="run lockstep demo missions over seeds, noise, controllers, config keys; report",
        usage="rovapp sweep [-h] [--jobs N | --cluster ADDRESS] [--spec-set KEY=VALUE] "
        "[--out DIR] [--no-progress] SPEC\n       rovapp sweep report DIR",
        description="rovapp sweep SPEC: run one lockstep `rovapp demo` mission per cell of the "
        "spec (a TOML file: the base config, the axes - seeds, noise scales, controller "
        "kinds, directions, the obstacle variant, any config key with a list of values or a "
        "seeded distribution - and an output directory; see docs/sweeps.md). Each run is "
        "deterministic from its parameters; its summary goes to DIR/runs/<cell>.json and "
        "one row of DIR/results.parquet (results.csv without pyarrow). A rerun skips the "
        "cells done (resume after a crash or Ctrl-C) and retries the failed ones; a failed "
        "run records its error and the sweep goes on. Exit 0 when every run finished, 1 "
        "when one failed, 2 for a bad spec.  rovapp sweep report DIR: per-cell means with "
        "95 % t confidence intervals, success rates with Wilson intervals, and plots of each "
        "metric against each axis (DIR/report.md, DIR/cells.csv, DIR/plots/).",
    )
    add_executor_arguments(parser)
    parser.add_argument("spec", metavar="SPEC", help="the sweep spec (TOML), or 'report'")
    parser.add_argument("directory", nargs="?", type=Path, help=argparse.SUPPRESS)
    parser.set_defaults(handler=_run)


def _run(args: argparse.Namespace) -> int:
    if args.spec == "report":
        if args.directory is None:
            raise UsageError("rovapp sweep report DIR: give the sweep's output directory")
        from rovapp.sweep.report import write_report

        report = write_report(args.directory)
        print(report.read_text(encoding="utf-8"), end="")
        return 0
    if args.directory is not None:
        raise UsageError(f"unexpected argument {str(args.directory)!r} after the spec")
    from rovapp.sweep.executors import make_executor
    from rovapp.sweep.sweeper import run_sweep

    with closing(make_executor(args.jobs, args.cluster)) as executor:
        outcome = run_sweep(
            Path(args.spec),
            executor,
            out=args.out,
            progress=not args.no_progress,
            sets=args.spec_sets,
        )
    print(
        f"{outcome.cells} cells: {outcome.ok} run now, {outcome.skipped} done before, "
        f"{outcome.failed} failed; table {outcome.table}",
        file=sys.stderr,
    )
    return 1 if outcome.failed else 0
