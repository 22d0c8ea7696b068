"""The acceptance missions, started when collection ends and run at the lowest CPU priority.

The paper's mission from ten random starts in both directions is 20 whole lockstep missions,
about half of the suite's CPU time (~18 CPU-s each). The runs are independent and
deterministic for their seed, so they need not wait for their test's turn: ``tests/conftest.py``
starts them here as soon as the test is collected, in spawned worker processes (a fresh
interpreter: no event loop or thread of pytest's inherited) at nice 19, and runs their test
last. At nice 19 they take only the CPU the rest of the suite leaves idle (one core of the
single-threaded pytest process, and the real-time tests, which mostly wait); they never slow
a real-time test, whose timing a busy machine can break. What is left when the test is
reached runs on the then idle machine.
"""

from __future__ import annotations

import ctypes
import multiprocessing
import os
import signal
import sys
from collections.abc import Iterable
from multiprocessing.pool import AsyncResult, Pool
from typing import Any

from rovapp.config import parse_config
from rovapp.demo import variants
from rovapp.demo.lockstep import run_in_lockstep_loop, run_lockstep

#: The ten random starts of the acceptance test (seeded start poses and noise).
SEEDS = range(10)

Outcome = tuple[int, dict[str, Any], bool]
_PR_SET_PDEATHSIG = 1  # <linux/prctl.h>


def _loaded(data: dict[str, Any], seed: int, direction: str) -> Any:
    overrides = variants.start_overrides(seed, data) | variants.direction_overrides(direction, data)
    return parse_config(variants.apply(data, overrides), "config.toml")


def mission(data: dict[str, Any], seed: int, direction: str) -> Outcome:
    """One full mission in a worker process: (seed, summary, neutral and disarmed at the end)."""
    result = run_in_lockstep_loop(
        run_lockstep(_loaded(data, seed, direction), max_sim_s=1800.0, step_s=1.0)
    )
    safe = not result.runner.autopilot.armed and set(result.runner.sim.motor_pwm) == {1500.0}
    summary = {k: v for k, v in result.summary.items() if k != "start_pose"}
    return seed, {**summary, "exit_status": result.exit_status}, safe


def _lowest_priority() -> None:
    os.nice(19)
    if sys.platform == "linux":
        # Die with pytest: a pytest killed outright (no session finish) left its workers
        # running whole missions for the rest of their queue.
        ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_PDEATHSIG, signal.SIGTERM)


class BackgroundMissions:
    """The acceptance missions of some directions, running in a pool from :meth:`start` on."""

    def __init__(self) -> None:
        self._pool: Pool | None = None
        self._runs: dict[str, list[AsyncResult[Outcome]]] = {}

    def start(self, data: dict[str, Any], directions: Iterable[str]) -> None:
        """Submit every seed of each direction (once per direction)."""
        todo = [d for d in dict.fromkeys(directions) if d not in self._runs]
        if not todo:
            return
        if self._pool is None:
            workers = max(1, min(len(SEEDS) * len(todo), os.cpu_count() or 1))
            spawn = multiprocessing.get_context("spawn")
            self._pool = spawn.Pool(workers, initializer=_lowest_priority)
        for direction in todo:
            self._runs[direction] = [
                self._pool.apply_async(mission, (data, seed, direction)) for seed in SEEDS
            ]

    def results(self, data: dict[str, Any], direction: str) -> list[Outcome]:
        """Wait for one direction's missions (starting them now if the hook did not)."""
        self.start(data, [direction])
        return [run.get() for run in self._runs[direction]]

    def pause(self) -> None:
        """Stop the workers (SIGSTOP) while a test that runs on the wall clock needs the CPU.

        Nice 19 is not enough there: on a VM whose two vCPUs share a core, a busy sibling
        slows the other thread whatever its priority, and the real firmware's tests with
        MAVSDK (which delivers on the wall clock) touched a wall twice so.
        """
        for worker in self._workers():
            os.kill(worker.pid, signal.SIGSTOP)  # type: ignore[arg-type]

    def resume(self) -> None:
        """Let the workers go on after :meth:`pause`."""
        for worker in self._workers():
            os.kill(worker.pid, signal.SIGCONT)  # type: ignore[arg-type]

    def _workers(self) -> list[multiprocessing.process.BaseProcess]:
        if self._pool is None:
            return []
        return [
            p
            for p in multiprocessing.active_children()
            if p.name.startswith("SpawnPoolWorker") and p.pid is not None
        ]

    def close(self) -> None:
        """Stop the workers: missions still running are abandoned (a failed or cut run)."""
        if self._pool is not None:
            self.resume()  # a stopped worker would not see the terminate
            self._pool.terminate()
            self._pool.join()
            self._pool = None
        self._runs.clear()


#: The session's missions (started by ``tests/conftest.py``).
BACKGROUND = BackgroundMissions()
