"""Contour behaviour: classify each new 5-range scan (wall 0 / corner 1), smoothed over n_s.

On every new sector scan the model's corner probability is computed and averaged over the last
``window`` (n_s = 4, the paper's Eq. 16) scans; the label and its confidence are published as
:class:`~rovapp.messages.ContourClass` on ``Topics.CONTOUR``. The behaviour commands no degree
of freedom, so :meth:`step` returns ``None``; it publishes only while active and fed.

The model is a trained classifier file loaded with the classifier's loader (any object with
``predict_proba(X) -> (P, 2)`` will do), or the built-in :class:`GeometricContourModel` with
``model = "geometric"``. Loading is file I/O, so it happens in :meth:`prepare`, never in the
constructor.
"""

from __future__ import annotations

import importlib
import math
from collections import deque
from collections.abc import Callable
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray
from pydantic import Field

from rovapp.behaviours.base import BehaviourBase
from rovapp.behaviours.geometric import GeometricContourModel
from rovapp.errors import PluginError
from rovapp.messages import BehaviourCommand, ContourClass, SonarScan, Topics
from rovapp.models import StrictModel
from rovapp.packaged import resolve_path
from rovapp.plugins import Lifecycle, PluginContext

__all__ = ["ContourBehaviour", "ContourConfig", "ScanModel"]


@runtime_checkable
class ScanModel(Protocol):
    """What the contour behaviour needs from a classifier."""

    def predict_proba(self, X: ArrayLike) -> NDArray[np.float64]:
        """Class probabilities, (P, 2): column 1 is the corner."""
        ...


class ContourConfig(StrictModel):
    """``[behaviours.contour]``."""

    model: str = Field(
        "package:contour-fit2felm.json",
        min_length=1,
        description="trained model file: a path, package:NAME for one shipped in rovapp/data "
        '(default: FIT2-FELM, 6 rules, trained on data/sonar_788.csv), or "geometric" for a '
        "non-learned baseline",
    )
    angles_deg: tuple[float, ...] = Field(
        (180.0, 172.0, 164.0, 156.0, 148.0),
        min_length=2,
        description="model input order: the sector angles of its columns",
    )
    window: int = Field(4, ge=1, le=64, description="moving-average length n_s")
    threshold: float = Field(0.5, gt=0, lt=1, description="corner if smoothed p > threshold")
    max_age_s: float = Field(2.0, gt=0, le=30, description="scan staleness limit")


def _default_loader(path: Path) -> ScanModel:
    # Imported lazily: the classifier package pulls in scikit-learn.
    module = importlib.import_module("rovapp.classifier")
    loader: Callable[[Path], Any] | None = getattr(module, "load_model", None)
    if loader is None:
        raise PluginError("contour", "rovapp.classifier provides no load_model()")
    model = loader(path)
    if not isinstance(model, ScanModel):
        raise PluginError("contour", f"{path}: the loaded model has no predict_proba()")
    return model


def resolve_model_path(model: str) -> Path:
    """The file a ``model`` setting names (:func:`rovapp.packaged.resolve_path`).

    ``package:NAME`` is in rovapp's data folder: the default ``package:contour-fit2felm.json``
    was trained on ``data/sonar_788.csv`` (docs/classifier.md). Anything else is a path.
    """
    return resolve_path(model)


class ContourBehaviour(BehaviourBase):
    """Wall/corner classification behaviour (publishes, commands nothing)."""

    Config = ContourConfig
    needs_mission = False

    def __init__(self, config: ContourConfig, ctx: PluginContext) -> None:
        super().__init__(config, ctx)
        self._sonar = self.latest(Topics.SONAR)
        loader = ctx.services.get("model_loader")
        self._loader: Callable[[Path], ScanModel] = loader if callable(loader) else _default_loader
        self._model: ScanModel | None = None
        self._history: deque[float] = deque(maxlen=config.window)
        self._angles: tuple[float, ...] = config.angles_deg
        self._corner_column = 1
        self._last_stamp: float | None = None
        self.rejected = 0
        self.classified = 0

    def prepare(self) -> None:
        """Load the model (file I/O: call once before the loop, e.g. in a worker thread).

        Raises:
            PluginError: the model cannot be loaded or has the wrong interface.
        """
        cfg: ContourConfig = self.config
        if cfg.model == "geometric":
            self._model = GeometricContourModel(cfg.angles_deg)
            return
        try:
            model = self._loader(resolve_model_path(cfg.model))
        except PluginError:
            raise
        except (OSError, ValueError) as exc:
            raise PluginError(self.name, f"cannot load model {cfg.model}: {exc}") from exc
        # A model file records its input order and class order; they win over the config.
        angles = tuple(getattr(model, "angles_deg", ()) or ())
        if angles:
            self._angles = tuple(float(a) for a in angles)
        found = getattr(model, "classes", None)
        classes = list(found if found is not None else getattr(model, "classes_", (0, 1)))
        if 1 not in classes:
            raise PluginError(self.name, f"{cfg.model}: model classes {classes} lack 1 (corner)")
        self._corner_column = classes.index(1)
        self._model = model

    def reset(self) -> None:
        """Forget the probability history too (a gap breaks the moving average)."""
        super().reset()
        self._history.clear()

    def _features(self, scan: SonarScan) -> NDArray[np.float64] | None:
        by_angle = dict(zip(scan.angles_deg, scan.ranges_m, strict=True))
        row = []
        for angle in self._angles:
            r = by_angle.get(angle)
            if r is None or not math.isfinite(r) or r <= 0:
                return None
            row.append(r)
        return np.asarray([row], dtype=np.float64)

    def compute(self, now: float) -> BehaviourCommand | None:
        """Classify a new sonar scan and publish its contour class; commands no DOF."""
        cfg: ContourConfig = self.config
        if self._model is None:
            raise PluginError(self.name, "prepare() was not called before the first step")
        scan = self.fresh(Topics.SONAR, self._sonar, now, cfg.max_age_s)
        if scan is None:
            return None
        if scan.stamp != self._last_stamp:
            self._last_stamp = scan.stamp
            x = self._features(scan)
            if x is None:
                self.rejected += 1
            else:
                p = float(self._model.predict_proba(x)[0, self._corner_column])
                self._history.append(p)
                self.classified += 1
                mean = sum(self._history) / len(self._history)
                label = int(mean > cfg.threshold)
                self.error = mean
                self.bus.publish(
                    Topics.CONTOUR,
                    ContourClass(scan.stamp, label, mean if label else 1.0 - mean, mean),
                )
        # Commands no DOF; returning None here is not starvation, so keep the history.
        return None

    def step(self, now: float) -> BehaviourCommand | None:
        """Classify a new scan if there is one; always returns ``None`` (no DOF)."""
        if self.state is not Lifecycle.ACTIVE:
            return None
        cfg: ContourConfig = self.config
        if self.bus.is_stale(Topics.SONAR, cfg.max_age_s):
            # A gap in the scans breaks the moving average, and the arbiter must not keep
            # reasoning on the last probability.
            self.reset()
        return self.compute(now)
