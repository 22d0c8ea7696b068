"""``rovapp dataset generate|from-recording``: sonar wall/corner data sets for the classifier."""

from __future__ import annotations

import argparse
import shlex
from pathlib import Path

from rovapp.errors import UsageError

__all__ = ["register", "run_generate"]


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the ``dataset`` command."""
    parser = sub.add_parser(
        "dataset",
        help="sonar data sets: generate in the simulator, or extract from recordings",
        description=__doc__,
    )
    actions = parser.add_subparsers(dest="action", metavar="ACTION", required=True)
    gen = actions.add_parser(
        "generate",
        help="simulate the paper's collection protocol and write CSV + .meta.json",
        description=(
            "Drive the simulated BlueROV2 at 30 mm/s past walls and into corners at several "
            "depths and places, read the five-angle sector with the simulated Ping360, detect "
            "the returns as a driver would, low-pass filter and label from ground truth."
        ),
    )
    gen.add_argument("--out", required=True, metavar="FILE", help="CSV file to write")
    gen.add_argument(
        "--records", type=int, default=788, metavar="N", help="number of sweeps (default 788)"
    )
    gen.add_argument(
        "--seed", type=int, default=0, metavar="N", help="seed of motion and sensor noise"
    )
    gen.set_defaults(handler=run_generate)
    from rovapp.ops.from_recording import register_from_recording

    register_from_recording(actions)


def run_generate(args: argparse.Namespace) -> int:
    """Handler of ``rovapp dataset generate``; returns the exit status."""
    from rovapp import __version__
    from rovapp.classifier.dataset import write_sonar_csv
    from rovapp.sim.config import SimConfig
    from rovapp.sim.dataset import (
        DatasetSpec,
        describe_geometry,
        describe_noise,
        generate_dataset,
        spec_dict,
    )

    out = Path(args.out)
    if args.records < 10:
        raise UsageError(f"--records must be at least 10, got {args.records}")
    if not 0 <= args.seed < 2**63:
        raise UsageError(f"--seed must be in 0..2**63-1, got {args.seed}")
    if not out.parent.is_dir():
        raise UsageError(f"{out}: directory {out.parent} does not exist")
    config = SimConfig(seed=args.seed)
    spec = DatasetSpec(records=args.records, seed=args.seed)
    ds = generate_dataset(spec, config)
    metadata = {
        "generator": "rovapp.sim.dataset",
        "version": __version__,
        "command": shlex.join(["rovapp", "dataset", "generate", *_argv_tail(args)]),
        "seed": args.seed,
        "protocol": spec_dict(spec),
        "noise": describe_noise(config),
        "geometry": describe_geometry(config),
        "label": "0 wall, 1 corner: corner when the most forward beam's centre ray meets the "
        "next wall (ground truth)",
        "stats": ds.stats,
    }
    write_sonar_csv(
        out,
        ds.ranges_m,
        ds.labels,
        ds.depth_m,
        angles_deg=ds.angles_deg,
        provenance=ds.provenance,
        metadata=metadata,
    )
    n = int(ds.labels.shape[0])
    corners = int(ds.labels.sum())
    print(f"{out}: {n} records, {n - corners} wall / {corners} corner, seed {args.seed}")
    return 0


def _argv_tail(args: argparse.Namespace) -> list[str]:
    return ["--out", str(args.out), "--records", str(args.records), "--seed", str(args.seed)]
