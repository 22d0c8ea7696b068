"""Test helpers for rovapp and its plugins: first-class fakes, a behaviour harness, closed loops.

* :class:`FakeSensor`, :class:`FakeOutput`, :class:`Journal` — a scripted sensor and a
  recording output stage, driven by the injected clock (:mod:`rovapp.testing.fakes`);
* :class:`BehaviourHarness`, :func:`advance_until` — one behaviour on its own bus and virtual
  clock, fed messages by hand (:mod:`rovapp.testing.harness`);
* :func:`run_closed_loop`, :func:`mission_config` — the whole app against the simulator, in
  lockstep, with the shipped mission config plus overlays (:mod:`rovapp.testing.closed_loop`).

Nothing here sleeps: time is a :class:`~rovapp.clock.VirtualClock` that the test advances.
"""

from __future__ import annotations

from rovapp.testing.closed_loop import mission_config, run_closed_loop
from rovapp.testing.fakes import FakeOutput, FakeSensor, Journal
from rovapp.testing.harness import BehaviourHarness, advance_until

__all__ = [
    "BehaviourHarness",
    "FakeOutput",
    "FakeSensor",
    "Journal",
    "advance_until",
    "mission_config",
    "run_closed_loop",
]
