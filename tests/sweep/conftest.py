from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from rovapp.sweep.executors import SerialExecutor
from rovapp.sweep.metrics import NOT_DETERMINISTIC
from rovapp.sweep.sweeper import run_sweep

ROOT = Path(__file__).resolve().parents[2]
SpecWriter = Callable[..., Path]


@pytest.fixture
def write_spec(tmp_path: Path) -> SpecWriter:
    """A spec file in tmp_path: ``[sweep]`` on the shipped config, then ``body``."""

    def write(
        body: str, *, name: str = "spec.toml", max_sim_s: float = 6.0, extra: str = ""
    ) -> Path:
        path = tmp_path / name
        base = (ROOT / "config.toml").as_posix()
        path.write_text(
            f'[sweep]\nbase = ["{base}"]\nout = "out"\nmax_sim_s = {max_sim_s}\n{extra}\n{body}',
            encoding="utf-8",
        )
        return path

    return write


def comparable(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Rows without the wall-clock columns, in cell order."""
    out = [{k: v for k, v in r.items() if k not in NOT_DETERMINISTIC} for r in rows]
    return sorted(out, key=lambda r: r["cell_id"])


@pytest.fixture(scope="session")
def serial_sweep(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Three short runs (seeds 1-3) in this process: the spec (results in spec.parent / out)."""
    d = tmp_path_factory.mktemp("serial")
    spec = d / "spec.toml"
    base = (ROOT / "config.toml").as_posix()
    spec.write_text(
        f'[sweep]\nbase = ["{base}"]\nout = "out"\nmax_sim_s = 6\n[axes]\nseed = [1, 2, 3]\n',
        encoding="utf-8",
    )
    outcome = run_sweep(spec, SerialExecutor(), progress=False)
    assert (outcome.cells, outcome.ok, outcome.failed, outcome.skipped) == (3, 3, 0, 0)
    return spec
