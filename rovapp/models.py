"""The base of every configuration model (kept apart so any module can use it without cycles)."""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict

__all__ = ["StrictModel"]


class StrictModel(BaseModel):
    """Base of every config model: frozen, unknown keys are errors, values validated on input."""

    model_config = ConfigDict(frozen=True, extra="forbid", validate_default=True)
