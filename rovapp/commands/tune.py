"""``rovapp tune``: search controller gains (any config keys) with Optuna over training seeds."""

from __future__ import annotations

import argparse
import sys
from contextlib import closing
from pathlib import Path

__all__ = ["register"]


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the ``tune`` command."""
    from rovapp.commands.sweep import add_executor_arguments

    parser = sub.add_parser(
        "tune",
        help="tune controller gains (any config keys) with Optuna over lockstep demo missions",
        description="Search the [tune.params] keys of the spec (a sweep spec with a [tune] "
        "table; see docs/sweeps.md) with Optuna's TPE sampler. Each trial runs the cells of "
        "the spec's [axes] on the training seeds ([tune] seeds) through the same executors as "
        "rovapp sweep; its value, minimised, is the mean over those runs of the weighted sum "
        "of the [tune.objective] metrics (failure_penalty for a run that failed, lacks a "
        "weighted metric or misses [tune] require; by default: collided or left a circuit "
        "undone). Runs go in stages of the executor's width and the median pruner stops a "
        "trial that is already worse than the median after a stage. The study is "
        "DIR/study.db (SQLite): a rerun resumes it. Writes DIR/best.toml (the tuned keys: an "
        "overlay, --config base --config DIR/best.toml, where the base has the tuned "
        "controller kind) and DIR/best-config.toml (the whole config). Exit 0, or 2 for a "
        "bad spec.",
    )
    add_executor_arguments(parser)
    parser.add_argument("spec", type=Path, metavar="SPEC", help="the tune spec (TOML)")
    parser.set_defaults(handler=_run)


def _run(args: argparse.Namespace) -> int:
    from rovapp.sweep.executors import make_executor
    from rovapp.sweep.tune import run_tune

    with closing(make_executor(args.jobs, args.cluster)) as executor:
        outcome = run_tune(
            args.spec, executor, out=args.out, progress=not args.no_progress, sets=args.spec_sets
        )
    params = ", ".join(
        f"{k} = {v:.6g}" if isinstance(v, float) else f"{k} = {v!r}"
        for k, v in outcome.best_params.items()
    )
    print(f"best objective {outcome.best_value:.6g}: {params}")
    print(
        f"{outcome.trials} trials in the study ({outcome.ran} run now); overlay "
        f"{outcome.overlay}, whole config {outcome.full_config}",
        file=sys.stderr,
    )
    return 0
