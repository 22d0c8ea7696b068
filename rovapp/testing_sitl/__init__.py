"""Test support for runs against the real ArduSub firmware (SITL): launcher, pilot, observer.

The firmware is not part of rovapp. A developer builds it from ArduPilot's sources
(``./waf configure --board sitl && ./waf sub``) and points :data:`SITL_ENV` at a launcher script
(``run-sitl``) that starts it on loopback with MAVLink TCP servers on ``5760 + 10·N`` (SERIAL0),
``5762 + 10·N`` (SERIAL1) and ``5763 + 10·N`` (SERIAL2) for ``SITL_INSTANCE=N``. Each TCP server
takes one client at a time, so every client here gets its own port:

- :class:`SitlProcess` starts the launcher on a free instance, waits (bounded) for the firmware's
  first HEARTBEAT and, on exit, ends the launcher's whole process group.
- :class:`GcsPilot` is a topside pilot (sysid 255, compid 190): 1 Hz GCS HEARTBEAT, MANUAL_CONTROL
  at 25 Hz when told, and COMMAND_LONG mode changes, arm and disarm.
- :class:`Observer` watches what the firmware reports (RC_CHANNELS, SERVO_OUTPUT_RAW, HEARTBEAT,
  STATUSTEXT) at a requested rate, from a sysid that is not the GCS's so it never counts as one.
- :class:`OverrideClient` stands in for rovapp's output stage (sysid 255, compid 191):
  RC_CHANNELS_OVERRIDE at a fixed rate and the one release frame.

Every client runs its own thread (socket reads and the periodic sends) and stamps what it sends
and receives with wall-clock :func:`time.time`, so samples of different clients compare
directly. Every wait is bounded; timeouts raise :class:`SitlTimeoutError`.

pymavlink decides between MAVLink 1 and 2 process-wide (``MAVLINK20`` in the environment) and
flips that switch when a connection first sees a MAVLink 2 frame. The clients here pin their own
connection to the MAVLink 2 codec instead, so they neither depend on nor change that global.
"""

from __future__ import annotations

from rovapp.sim.sitl.instances import SitlError, SitlPorts, free_instance, sitl_ports
from rovapp.testing_sitl.clients import (
    CommandAck,
    GcsPilot,
    HeartbeatSample,
    MavClient,
    Observer,
    OverrideClient,
    Sample,
    StatusText,
    manual_control_pwm,
)
from rovapp.testing_sitl.firmware import (
    CHANNEL_FORWARD,
    CHANNEL_LATERAL,
    CHANNEL_THROTTLE,
    CHANNEL_YAW,
    NEUTRAL_PWM,
    RC_IGNORE,
    RC_RELEASE,
    ROVAPP_CHANNELS,
    SITL_ENV,
    SitlProcess,
    SitlTimeoutError,
    find_sitl,
    sitl_skip_reason,
)
from rovapp.vehicle.session import ARDUSUB_MODES

__all__ = [
    "ARDUSUB_MODES",
    "CHANNEL_FORWARD",
    "CHANNEL_LATERAL",
    "CHANNEL_THROTTLE",
    "CHANNEL_YAW",
    "NEUTRAL_PWM",
    "RC_IGNORE",
    "RC_RELEASE",
    "ROVAPP_CHANNELS",
    "SITL_ENV",
    "CommandAck",
    "GcsPilot",
    "HeartbeatSample",
    "MavClient",
    "Observer",
    "OverrideClient",
    "Sample",
    "SitlError",
    "SitlPorts",
    "SitlProcess",
    "SitlTimeoutError",
    "StatusText",
    "find_sitl",
    "free_instance",
    "manual_control_pwm",
    "sitl_ports",
    "sitl_skip_reason",
]
