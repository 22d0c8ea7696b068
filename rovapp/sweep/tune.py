"""``rovapp tune SPEC``: search config keys with Optuna, each trial a small sweep over seeds.

A trial draws one value per ``[tune.params]`` key (TPE sampler, seeded), runs the cells of the
spec's ``[axes]`` (their ``seed`` axis replaced by ``[tune] seeds``, the training seeds) with
those values through the sweep's executor, and scores them: the objective of one run is the
weighted sum of its summary metrics (``[tune.objective]``), ``failure_penalty`` when the run
failed, lacks a weighted metric or misses ``require`` (by default: it collided or left a
planned circuit undone); the trial's value is
the mean over its runs, minimised. Runs go in stages of the executor's width; after each stage
the running mean is reported, and the median pruner stops a trial that is already worse than
the median of earlier trials at that stage — so a trial whose first runs fail ends early.

The study lives in ``DIR/study.db`` (SQLite): a rerun goes on to ``trials`` finished trials.
"""

from __future__ import annotations

import hashlib
import json
import math
import statistics
import threading
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

from pydantic import Field, ValidationError, field_validator, model_validator

from rovapp.config import format_validation_error
from rovapp.demo import variants
from rovapp.errors import ConfigError, RovappError, UsageError
from rovapp.models import StrictModel
from rovapp.sweep import store
from rovapp.sweep.cells import Cell, expand, load_base
from rovapp.sweep.executors import Executor
from rovapp.sweep.metrics import METRICS, flatten, success
from rovapp.sweep.progress import SweepProgress
from rovapp.sweep.runner import CellResult
from rovapp.sweep.spec import SeedRange, Seeds, SweepSpec, check_out, load_spec, resolve
from rovapp.sweep.sweeper import check_cells, tasks_of

__all__ = ["Param", "TuneOutcome", "TuneSection", "run_tune", "run_value"]


class Param(StrictModel):
    """One searched key: a range (``low``, ``high``, ``log``, ``step``, ``integer``) or choices."""

    low: float | None = None
    high: float | None = None
    log: bool = False
    step: float | None = Field(None, gt=0)
    integer: bool = False
    choices: list[bool | int | float | str] | None = None

    @model_validator(mode="after")
    def _shape(self) -> Param:
        if self.choices is not None:
            if self.low is not None or self.high is not None or not self.choices:
                raise ValueError("give either non-empty choices or low and high, not both")
            return self
        if self.low is None or self.high is None or not self.low < self.high:
            raise ValueError("a range needs low < high (or give choices)")
        if self.log and self.low <= 0:
            raise ValueError(f"log = true needs low > 0, got {self.low}")
        if self.log and self.step is not None:
            raise ValueError("log = true and step cannot be combined (Optuna)")
        return self


class TuneSection(StrictModel):
    """The ``[tune]`` table."""

    trials: int = Field(ge=1, le=100_000, description="finished trials the study should have")
    seeds: Seeds = Field(description="training seeds of every trial")
    objective: dict[str, float] = Field(
        description="metric = weight; the weighted sum is minimised"
    )
    params: dict[str, Param] = Field(description="dotted config key = its search space")
    sampler_seed: int = Field(0, ge=0, description="seed of the TPE sampler")
    failure_penalty: float = Field(100.0, description="a failed run's objective")
    require: Literal["success", "no_collision", "ran"] = Field(
        "success",
        description="what a run must achieve not to score failure_penalty: success (every "
        "planned circuit, no collision), no_collision, or ran (no error)",
    )
    startup_trials: int = Field(5, ge=0, description="trials before the pruner may prune")
    parallel_trials: int = Field(1, ge=1, le=1024, description="trials at once (1: reproducible)")
    study: str = Field("rovapp-tune", min_length=1, description="study name in DIR/study.db")

    @field_validator("objective")
    @classmethod
    def _objective(cls, v: dict[str, float]) -> dict[str, float]:
        bad = [m for m in v if m not in METRICS or m == "exit_reason"]
        if bad:
            allowed = ", ".join(m for m in METRICS if m != "exit_reason")
            raise ValueError(f"unknown metric {bad[0]!r}; allowed: {allowed}")
        if not v:
            raise ValueError("give at least one metric = weight")
        return v

    @field_validator("params")
    @classmethod
    def _params(cls, v: dict[str, Param]) -> dict[str, Param]:
        for key in v:
            parts = key.split(".")
            if len(parts) < 2 or not all(parts):
                raise ValueError(f"{key!r}: a key must be a dotted config path")
        if not v:
            raise ValueError("give at least one key to search")
        return v

    def seed_list(self) -> list[int]:
        """The training seeds."""
        return self.seeds.values() if isinstance(self.seeds, SeedRange) else list(self.seeds)


@dataclass(frozen=True)
class TuneOutcome:
    """What the study found."""

    trials: int
    ran: int
    best_value: float
    best_params: Mapping[str, Any]
    overlay: Path
    full_config: Path


def run_value(result: CellResult, tune: TuneSection) -> float:
    """One run's objective: the weighted sum of its metrics, or the failure penalty."""
    if result.status != "ok" or result.summary is None:
        return tune.failure_penalty
    if tune.require == "success" and not success(result.summary):
        return tune.failure_penalty
    if tune.require == "no_collision" and result.summary["collisions"] > 0:
        return tune.failure_penalty
    flat = flatten(result.summary)
    values = [flat[m] for m in tune.objective]
    if any(v is None or (isinstance(v, float) and math.isnan(v)) for v in values):
        return tune.failure_penalty
    return sum(w * float(v) for w, v in zip(tune.objective.values(), values, strict=True))


def _load(spec_path: Path, sets: Sequence[str]) -> tuple[SweepSpec, TuneSection]:
    spec = load_spec(spec_path, sets)
    if spec.tune is None:
        raise ConfigError(str(spec_path), "tune: the [tune] table is missing (see docs/sweeps.md)")
    try:
        tune = TuneSection.model_validate(spec.tune)
    except ValidationError as exc:
        raise format_validation_error(str(spec_path), exc, "tune", TuneSection) from None
    if spec.arms:
        raise ConfigError(str(spec_path), "arms: rovapp tune tunes one variant; remove [[arms]]")
    return spec, tune


def _suggest(trial: Any, key: str, p: Param) -> Any:
    if p.choices is not None:
        return trial.suggest_categorical(key, p.choices)
    assert p.low is not None  # a range: checked on input
    assert p.high is not None
    if p.integer:
        step = int(p.step) if p.step is not None else 1
        return trial.suggest_int(key, int(p.low), int(p.high), step=step, log=p.log)
    return trial.suggest_float(key, p.low, p.high, step=p.step, log=p.log)


def run_tune(
    spec_path: Path,
    executor: Executor,
    *,
    out: Path | None = None,
    progress: bool = True,
    sets: Sequence[str] = (),
) -> TuneOutcome:
    """Run (or resume) the study of ``spec_path``; write the best values as TOML.

    Writes ``DIR/best.toml`` (the tuned keys: an overlay for ``--config base --config
    best.toml`` when the base has the tuned controller kind, else for a sweep arm of that
    controller) and ``DIR/best-config.toml`` (the whole config: base, controller variant,
    tuned keys; usable alone).

    Raises:
        ConfigError: the spec is invalid, or a trial's config would be (checked on the
            search space's bounds before the first trial).
    """
    import optuna

    spec, tune = _load(spec_path, sets)
    if tune.parallel_trials > 1 and executor.width < 2:
        raise UsageError(
            f"{spec_path}: tune.parallel_trials = {tune.parallel_trials} needs runs in "
            "parallel: --jobs 2 or more, or --cluster"
        )
    base = load_base(spec_path, spec)
    seeds = tune.seed_list()
    template = expand(
        spec.model_copy(update={"axes": spec.axes.model_copy(update={"seed": seeds})}), base
    )
    directory = check_out(spec_path, out if out is not None else resolve(spec_path, spec.sweep.out))
    _check_bounds(spec_path, template, tune)
    directory.mkdir(parents=True, exist_ok=True)
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    study = optuna.create_study(
        study_name=tune.study,
        storage=f"sqlite:///{directory / 'study.db'}",
        load_if_exists=True,
        direction="minimize",
        sampler=optuna.samplers.TPESampler(seed=tune.sampler_seed),
        pruner=optuna.pruners.MedianPruner(n_startup_trials=tune.startup_trials),
    )
    _fail_interrupted(study)
    # a resumed study must not draw the first trials' values again: the sampler's seed moves
    # on with the trials already there (the same history, the same draws)
    study.sampler = optuna.samplers.TPESampler(seed=tune.sampler_seed + len(study.trials))
    finished = optuna.trial.TrialState.COMPLETE, optuna.trial.TrialState.PRUNED
    todo = max(0, tune.trials - len(study.get_trials(states=finished)))
    lock = threading.Lock()  # run files and the bar from several trial threads

    def objective(trial: Any) -> float:
        values = {k: _suggest(trial, k, p) for k, p in tune.params.items()}
        cells = [_with(c, values) for c in template]
        scores: list[float] = []
        width = max(1, executor.width // tune.parallel_trials)
        for start in range(0, len(cells), width):
            stage = cells[start : start + width]
            for result in executor.run(tasks_of(spec, stage, str(spec_path))):
                with lock:
                    store.write_result(directory, result)
                scores.append(run_value(result, tune))
            trial.report(statistics.fmean(scores), step=len(scores))
            if len(scores) < len(cells) and trial.should_prune():
                raise optuna.TrialPruned
        return statistics.fmean(scores)

    done_before = tune.trials - todo
    with SweepProgress(todo, done_before, enabled=progress, label="tune", unit="trials") as bar:
        study.optimize(
            objective,
            n_trials=todo,
            n_jobs=tune.parallel_trials,
            callbacks=[lambda _s, t: bar.advance(ok=t.state == optuna.trial.TrialState.COMPLETE)],
        )
    complete = study.get_trials(states=(optuna.trial.TrialState.COMPLETE,))
    if not complete:
        raise RovappError(
            f"{spec_path}: no trial completed (all {len(study.trials)} pruned or failed)"
        )
    best = min(complete, key=lambda t: (t.value, t.number))
    assert best.value is not None  # a complete trial has its value
    overlay = directory / "best.toml"
    full = directory / "best-config.toml"
    _write_best(overlay, full, spec, base, best, spec_path)
    return TuneOutcome(len(study.trials), todo, float(best.value), dict(best.params), overlay, full)


def _with(cell: Cell, values: Mapping[str, Any]) -> Cell:
    """``cell`` with the trial's values set last (its id names them too)."""
    digest = hashlib.sha256(json.dumps(values, sort_keys=True).encode()).hexdigest()[:12]
    return Cell(
        dict(cell.params) | dict(values),
        variants.apply(cell.data, values),
        f"{cell.cell_id}-{digest}",
    )


def _check_bounds(spec_path: Path, template: Sequence[Cell], tune: TuneSection) -> None:
    """The configs at the search space's corners (low, high, every choice) must be valid."""
    first = template[:1]
    for key, p in tune.params.items():
        values = p.choices if p.choices is not None else [p.low, p.high]
        for value in values:
            v = int(value) if p.integer and isinstance(value, float) else value
            check_cells(spec_path, [_with(c, {key: v}) for c in first])


def _fail_interrupted(study: Any) -> None:
    # trials left RUNNING by a crash or Ctrl-C never finish: mark them failed, then go on
    import optuna

    for t in study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.RUNNING,)):
        study.tell(t.number, state=optuna.trial.TrialState.FAIL)


def _write_best(
    overlay: Path, full: Path, spec: SweepSpec, base: Any, best: Any, spec_path: Path
) -> None:
    import tomli_w

    head = (
        f"# rovapp tune {spec_path.name}: trial {best.number}, objective {best.value:.6g}\n"
        f"# (mean over the training seeds; lower is better)\n"
    )
    overlay.write_text(head + tomli_w.dumps(variants.apply({}, best.params)), encoding="utf-8")
    data = dict(base.layered.data)
    kinds = spec.axes.controller
    if kinds and kinds[0] != "base":
        data = variants.apply(data, variants.controller_overrides(kinds[0], data))
    data = variants.apply(data, best.params)
    full.write_text(head + tomli_w.dumps(data), encoding="utf-8")
