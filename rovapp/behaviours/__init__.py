"""The built-in behaviour plugins of the Hierarchical Navigation Strategy (low level).

Each is registered under the ``rovapp.behaviours`` entry-point group exactly like a third-party
plugin: ``heading`` (yaw), ``depth`` (heave), ``edge`` (sway), ``cruise`` (surge) and
``contour`` (wall/corner classification, publishes :class:`~rovapp.messages.ContourClass`).
They read the mission's references through :class:`MissionReferences`
(``ctx.services["mission"]``).
"""

from __future__ import annotations

from rovapp.behaviours.base import BehaviourBase
from rovapp.behaviours.references import MissionReferences, StaticReferences, WallSide

__all__ = ["BehaviourBase", "MissionReferences", "StaticReferences", "WallSide"]
