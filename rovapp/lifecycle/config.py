"""``[app.takeover]``: how the pilot-takeover watch tells a pilot's input from rovapp's own."""

from __future__ import annotations

from pydantic import Field

from rovapp.models import StrictModel

__all__ = ["TakeoverConfig"]


class TakeoverConfig(StrictModel):
    """The pilot-takeover watch (``rovapp.lifecycle.takeover``).

    ArduSub reports in RC_CHANNELS the value each input channel has *now*: rovapp's override,
    or the pilot's MANUAL_CONTROL (scaled by the joystick gain), whichever was written last. A
    value on a channel rovapp drives that is none of rovapp's recent values is a pilot's,
    centred sticks included (a GCS joystick at rest still sends MANUAL_CONTROL, and two
    writers on one channel fight: rovapp would get a fraction of its authority); the first such
    sample makes rovapp hold its frames back (the autopilot keeps rovapp's last value
    meanwhile), so the next samples show the pilot's input alone; a second one within
    ``confirm_window_s`` is a takeover.
    """

    enabled: bool = Field(True, description="watch RC_CHANNELS for a pilot's input while engaged")
    tolerance_us: int = Field(
        20, ge=1, le=200, description="a reported value this close to one rovapp sent is rovapp's"
    )
    history_s: float = Field(
        1.0, gt=0.0, le=10.0, description="how far back rovapp's own frames are remembered"
    )
    confirm_samples: int = Field(
        2, ge=1, le=20, description="pilot samples within confirm_window_s that make a takeover"
    )
    confirm_window_s: float = Field(
        0.25,
        gt=0.0,
        le=2.0,
        description="after the first pilot sample rovapp holds its frames back this long "
        "waiting for confirmation, then carries on",
    )
    rc_channels_hz: float = Field(
        50.0,
        ge=2.0,
        le=100.0,
        description="RC_CHANNELS rate requested from the autopilot (added to [vehicle] streams "
        "when they ask for less): more samples, a faster takeover",
    )
    reboot_gap_s: float = Field(
        1.6,
        gt=1.0,
        le=30.0,
        description="a HEARTBEAT gap this long before a disarm or mode change means the "
        "autopilot rebooted (a fault), not that the pilot acted",
    )
