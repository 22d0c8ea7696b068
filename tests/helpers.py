"""Helpers shared by test modules (import as ``tests.helpers``)."""

from __future__ import annotations

from importlib.metadata import EntryPoint, distributions
from pathlib import Path

FIXTURES = Path(__file__).parent / "fixtures"
PLUGIN_DIST = FIXTURES / "plugindist"
DUP_DIST = FIXTURES / "dupdist"
#: ``python -c SIM_MAIN CONFIG`` runs ``rovapp sim --config CONFIG`` in a child process.
SIM_MAIN = "import argparse, sys; from rovapp.commands.sim import run; sys.exit(run(argparse.Namespace(files=[sys.argv[1]])))"  # noqa: E501


def dist_entry_points(*paths: Path) -> list[EntryPoint]:
    """The rovapp entry points of the distributions found in ``paths`` only."""
    eps: list[EntryPoint] = []
    for dist in distributions(path=[str(p) for p in paths]):
        eps += [ep for ep in dist.entry_points if ep.group.startswith("rovapp.")]
    return eps
