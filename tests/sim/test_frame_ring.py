"""The simulator loop's frame-timing window: the latest samples, in order, in fixed memory."""

from __future__ import annotations

from rovapp.sim.runner import _Ring


def test_the_window_keeps_the_latest_samples_in_order_across_wrap_arounds() -> None:
    ring = _Ring(5)
    assert ring.values() == ()
    for i in range(3):
        ring.append(float(i))
    assert ring.values() == (0.0, 1.0, 2.0)
    for i in range(3, 13):
        ring.append(float(i))
        expected = tuple(float(k) for k in range(max(0, i - 4), i + 1))
        assert ring.values() == expected
