"""``rovapp sweep SPEC``: expand the cells, run those not done, write the table."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from rovapp import __version__
from rovapp.config import parse_config
from rovapp.errors import ConfigError
from rovapp.plugins import PluginRegistry
from rovapp.sweep import store
from rovapp.sweep.cells import Cell, expand, load_base
from rovapp.sweep.executors import Executor
from rovapp.sweep.progress import SweepProgress
from rovapp.sweep.runner import CellTask
from rovapp.sweep.spec import SweepSpec, check_out, load_spec, resolve

__all__ = ["SweepOutcome", "check_cells", "plan", "run_sweep", "tasks_of"]


@dataclass(frozen=True)
class SweepOutcome:
    """What one ``rovapp sweep`` did."""

    cells: int
    skipped: int
    ok: int
    failed: int
    table: Path


def check_cells(spec_path: Path, cells: Sequence[Cell]) -> None:
    """Validate every cell's config before any run, so a bad axis value is a usage error.

    Raises:
        ConfigError: naming the spec file, the cell's parameters and the config's complaint.
    """
    registry = PluginRegistry.discover()
    for cell in cells:
        try:
            parse_config(dict(cell.data), "<cell>", registry)
        except ConfigError as exc:
            params = ", ".join(f"{k}={v!r}" for k, v in cell.params.items())
            raise ConfigError(
                str(spec_path), f"the cell {params} is not a valid config: {exc.message}"
            ) from None


def plan(
    spec_path: Path, out: Path | None = None, sets: Sequence[str] = ()
) -> tuple[SweepSpec, list[Cell], Path]:
    """Read the spec and its configs, expand and validate the cells, choose the output dir.

    Raises:
        ConfigError: the spec, a config it names, or a cell's config is invalid.
    """
    spec = load_spec(spec_path, sets)
    base = load_base(spec_path, spec)
    cells = expand(spec, base, spec_file=str(spec_path))
    check_cells(spec_path, cells)
    directory = check_out(spec_path, out if out is not None else resolve(spec_path, spec.sweep.out))
    return spec, cells, directory


def tasks_of(spec: SweepSpec, cells: Sequence[Cell], source: str) -> list[CellTask]:
    """The runs of ``cells`` as tasks for an executor."""
    return [
        CellTask(
            c.cell_id,
            dict(c.params),
            dict(c.data),
            spec.sweep.max_sim_s,
            spec.sweep.log_level,
            __version__,
            source,
        )
        for c in cells
    ]


def _record_spec(spec_path: Path, sets: Sequence[str], directory: Path) -> None:
    # what ran, for the record: the spec as written, and the --spec-set values over it
    text = spec_path.read_text(encoding="utf-8")
    if sets:
        text += "\n# --spec-set over the file above:\n" + "".join(f"#   {s}\n" for s in sets)
    (directory / "spec.toml").write_text(text, encoding="utf-8")


def run_sweep(
    spec_path: Path,
    executor: Executor,
    *,
    out: Path | None = None,
    progress: bool = True,
    sets: Sequence[str] = (),
) -> SweepOutcome:
    """Run every cell of the spec not yet done in its output directory; write the table.

    The table is written also when the sweep is interrupted (Ctrl-C): it then holds the runs
    finished so far, and a rerun goes on from there.
    """
    spec, cells, directory = plan(spec_path, out, sets)
    directory.mkdir(parents=True, exist_ok=True)
    _record_spec(spec_path, sets, directory)
    done = store.done_ids(directory)
    todo = [c for c in cells if c.cell_id not in done]
    ok = failed = 0
    try:
        with SweepProgress(len(todo), len(cells) - len(todo), enabled=progress) as bar:
            for result in executor.run(tasks_of(spec, todo, str(spec_path))):
                store.write_result(directory, result)
                ok += result.status == "ok"
                failed += result.status != "ok"
                bar.advance(ok=result.status == "ok")
    finally:
        table = store.write_table(directory, [c.cell_id for c in cells], spec.sweep.metrics)
    return SweepOutcome(len(cells), len(cells) - len(todo), ok, failed, table)
