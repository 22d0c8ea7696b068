"""The HNS plan: acquire the nearest wall, follow circuits at each depth, turn corners, finish.

Phases (:class:`Phase`)::

    SCAN ─► ALIGN ─► APPROACH ─► FOLLOW ⇄ TURN ─► REACQUIRE ─► FOLLOW ...
                                   │ (circuits done at this depth)
                                   ├─► DEPTH_CHANGE ─► FOLLOW (next depth)
                                   └─► SURFACE ─► FINISHED

* **SCAN** (random start): turn on the spot one full revolution, remembering the heading at
  which the Ping1D (beam towards the wall side) read the shortest distance: the nearest wall is
  then perpendicular to the beam. **ALIGN** turns to that heading, **APPROACH** closes to d_w.
* **FOLLOW**: heading parallel to the wall (the heading behaviour's β_cp + θ_m), edge distance
  d_w of the current wall, surge at cruise speed. A corner is the contour classification's
  smoothed label 1 (armed only after the wall was seen as a wall, and after
  ``min_wall_time_s``), or — a safety net counted separately — the sonar's most forward beam
  showing the next wall closer than ``front_stop_m``.
* **TURN**: 90° towards the open side (starboard for 1-2-3-4), surge 0; **REACQUIRE** holds the
  new wall's d_w until the distance settles, then FOLLOW resumes on the next wall.
* After 4 walls a circuit is complete; after ``circuits_per_depth`` circuits the next depth is
  taken (**DEPTH_CHANGE**, holding the wall) or, after the last depth, **SURFACE**, then
  **FINISHED**: the mission publishes neutral then disarm requests for the output stage.
* Every phase has a timeout; exceeding one (or the whole mission's) aborts: surface, neutral,
  disarm.

The mission implements :class:`~rovapp.behaviours.references.MissionReferences` for the
behaviours, and publishes :class:`MissionStatus` on :data:`MISSION_STATUS` each step and
:class:`VehicleRequest` on :data:`VEHICLE_REQUEST` when it ends.
"""

from rovapp.mission.config import MissionConfig, MissionTimeouts
from rovapp.mission.machine import Mission
from rovapp.mission.status import (
    MISSION_STATUS,
    VEHICLE_REQUEST,
    MissionStatus,
    Phase,
    VehicleRequest,
)

__all__ = [
    "MISSION_STATUS",
    "VEHICLE_REQUEST",
    "Mission",
    "MissionConfig",
    "MissionStatus",
    "MissionTimeouts",
    "Phase",
    "VehicleRequest",
]
