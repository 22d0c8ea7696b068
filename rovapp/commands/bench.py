"""``rovapp bench``: the whole product's benchmark suite, with the machine's description."""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

from rovapp.commands._common import add_config_argument, config_spec, load_from_args

__all__ = ["register", "run"]

# rovapp.bench.suite.SECTIONS, repeated so that --help does not import the suite (a test
# keeps the two equal)
_SECTIONS = ("classifier", "reducers", "controllers", "simulator", "wake", "latency", "processes")


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the ``bench`` command."""
    parser = sub.add_parser(
        "bench",
        help="measure classifier, controllers, latency, CPU, memory, start-up and simulator speed",
        description="Run every benchmark in one process and print the figures with the "
        "machine's description and the issue-9 targets: classifier CV and prediction for the "
        "five models, type-reducer ratios, controller/arbiter/control-cycle cost, end-to-end "
        "control latency and CPU share at nominal rates against `rovapp sim` (next to the "
        "fixed-rate loop, control_trigger = [], as a peer), the CPU share, peak RSS and "
        "start-up time of `rovapp run` as its own process (CPU on the idle machine and with "
        "every core kept busy by a nice-19 load), the lockstep real-time factors, and the "
        "machine's wake-up penalty (a sendto and a piece of Python work timed right after an "
        "idle pause and warm: what every idle-to-busy transition of the app pays). Takes a few "
        "minutes; --quick is a smoke run whose figures are not meaningful. Exit 0 when it ran "
        "(missed targets are reported, not failed), 1 when a section could not run.",
    )
    add_config_argument(parser)
    out = parser.add_mutually_exclusive_group()
    out.add_argument("--json", action="store_true", help="print the results as JSON")
    out.add_argument(
        "--markdown",
        action="store_true",
        help="print the results as Markdown (the format of bench/RESULTS.md)",
    )
    parser.add_argument(
        "--quick", action="store_true", help="tiny budgets (seconds, not minutes): a smoke run"
    )
    parser.add_argument(
        "--only",
        action="append",
        choices=_SECTIONS,
        metavar="SECTION",
        help=f"run only this section (repeatable): {', '.join(_SECTIONS)}",
    )
    parser.set_defaults(handler=run)


def _command_line(args: argparse.Namespace) -> str:
    parts = ["rovapp bench"]
    if args.quick:
        parts.append("--quick")
    for name in args.only or ():
        parts.append(f"--only {name}")
    parts.append("--markdown")
    return " ".join(parts)


def run(args: argparse.Namespace) -> int:
    """Handler of ``rovapp bench``: run the suite, print it, 1 if a section errored."""
    from rovapp.commands.config import to_toml
    from rovapp.logs import configure_logging

    layers = load_from_args(args)  # a bad config or overlay: exit 2 before anything runs
    spec = config_spec(args)
    # The in-process sections run the app: keep its log lines out of the figures.
    configure_logging("error", "json")
    with tempfile.TemporaryDirectory(prefix="rovapp-bench-") as tmp:
        if len(layers.layered.layers) == 1 and spec.files:
            path = spec.files[0]
        else:
            # The suite reads one file (and hands it to `rovapp run` / `rovapp sim`): the
            # merged layers, written out.
            path = Path(tmp) / "merged-config.toml"
            path.write_text(to_toml(layers.layered.data), encoding="utf-8")
        return _run_suite(args, path)


def _run_suite(args: argparse.Namespace, path: Path) -> int:
    from rovapp.bench.common import finite_json
    from rovapp.bench.report import render_markdown, render_text
    from rovapp.bench.suite import run_suite

    def progress(name: str) -> None:
        print(f"rovapp bench: {name} ...", file=sys.stderr, flush=True)

    result = run_suite(path, quick=args.quick, only=args.only, progress=progress)
    if args.json:
        print(json.dumps(finite_json(result), indent=2, allow_nan=False, default=str))
    elif args.markdown:
        sys.stdout.write(render_markdown(result, _command_line(args)))
    else:
        sys.stdout.write(render_text(result))
    failed = any("error" in s for s in result["sections"].values())
    return 1 if failed else 0
