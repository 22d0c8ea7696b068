"""Operations on the vehicle: systemd notify and watchdog, install, status, recording, live view.

Each module has one job and none is imported by the control path except :mod:`rovapp.ops.watchdog`
(the tiny ``heartbeat()`` interface the control loop calls every cycle).
"""

from __future__ import annotations

__all__: list[str] = []
