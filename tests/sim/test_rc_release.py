"""RC override release as the real firmware does it (measured on ArduSub 4.7 SITL, tests/sitl).

With a receiver (SITL's default) a 0 hands the channel back at once (1500); without one
(``SIM_RC_FAIL=1``, a BlueROV2) the last override stays until RC_OVERRIDE_TIME; a 1500 frame is
neutral at once either way — which is why rovapp's yield sends neutral, then the release.
"""

from __future__ import annotations

import pytest

from rovapp.sim.autopilot.rc import RcInput

KEEP = 65535


def frame(ch5: int) -> list[int]:
    return [KEEP, KEEP, KEEP, KEEP, ch5, KEEP, KEEP, KEEP]


def test_release_with_a_receiver_is_neutral_at_once() -> None:
    rc = RcInput(3.0, receiver=True)
    rc.override(frame(1600), 0.0)
    rc.override(frame(0), 1.0)
    assert rc.channels(1.0)[4] == 1500


def test_release_without_a_receiver_keeps_the_last_override_until_it_expires() -> None:
    rc = RcInput(3.0, receiver=False)
    rc.override(frame(1600), 0.0)
    rc.override(frame(0), 1.0)
    assert rc.channels(2.9)[4] == 1600
    assert rc.channels(3.01)[4] == 1500  # expires from the last *value*, not the release


@pytest.mark.parametrize("receiver", [True, False])
def test_neutral_then_release_is_neutral_at_once_either_way(receiver: bool) -> None:
    rc = RcInput(3.0, receiver=receiver)
    rc.override(frame(1600), 0.0)
    rc.override(frame(1500), 1.0)
    rc.override(frame(0), 1.0)
    assert rc.channels(1.0)[4] == 1500
    assert rc.channels(5.0)[4] == 1500
