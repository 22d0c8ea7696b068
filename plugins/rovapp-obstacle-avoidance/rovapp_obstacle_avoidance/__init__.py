"""rovapp-obstacle-avoidance: an example third-party behaviour plugin for rovapp.

The behaviour class is published under the entry point ``obstacle_avoidance`` in the group
``rovapp.behaviours`` (see this package's ``pyproject.toml``); docs/writing-plugins.md walks
through it.
"""

from rovapp_obstacle_avoidance.behaviour import (
    AvoidState,
    ObstacleAvoidance,
    ObstacleAvoidanceConfig,
)

__all__ = ["AvoidState", "ObstacleAvoidance", "ObstacleAvoidanceConfig"]
