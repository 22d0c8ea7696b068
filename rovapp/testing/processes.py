"""A fake child process for harness tests: it reacts to signals as told, without running.

:class:`FakeProcesses` is the ``spawn`` and ``signal_group`` pair of
:class:`rovapp.demo.children.Children`: every spawned :class:`FakeProcess` gets a pid, and a
group signal reaches the fake with that pid. Nothing waits: a fake that ignores SIGTERM
raises ``subprocess.TimeoutExpired`` from ``wait(timeout)`` at once.
"""

from __future__ import annotations

import signal
import subprocess
from collections.abc import Sequence
from typing import Any

__all__ = ["FakeProcess", "FakeProcesses"]


class FakeProcess:
    """A child that exits on the signals it honours (SIGKILL always).

    Args:
        pid: its process id.
        argv: the command line it was started with.
        honours: signals that end it (SIGTERM by default; empty: it ignores SIGTERM).
        exited: the exit status if it already ended by itself.
    """

    def __init__(
        self,
        pid: int,
        argv: Sequence[str] = (),
        *,
        honours: Sequence[int] = (signal.SIGTERM,),
        exited: int | None = None,
    ) -> None:
        self.pid = pid
        self.argv = list(argv)
        self.honours = set(honours) | {signal.SIGKILL}
        self.returncode = exited
        #: Every signal it received, in order.
        self.signals: list[int] = []
        #: ``wait`` calls, with their timeout.
        self.waits: list[float | None] = []
        self.spawn_kwargs: dict[str, Any] = {}

    def deliver(self, sig: int) -> None:
        """Receive ``sig`` (as the kernel would deliver it to the process group)."""
        if self.returncode is not None:
            raise ProcessLookupError(self.pid)
        self.signals.append(sig)
        if sig in self.honours:
            self.returncode = -sig

    def poll(self) -> int | None:
        """The exit status, or ``None`` while it 'runs'."""
        return self.returncode

    def wait(self, timeout: float | None = None) -> int:
        """The exit status; ``TimeoutExpired`` (immediately) while it would still run."""
        self.waits.append(timeout)
        if self.returncode is None:
            if timeout is None:
                msg = f"fake process {self.pid} would wait forever"
                raise AssertionError(msg)
            raise subprocess.TimeoutExpired(self.argv, timeout)
        return self.returncode


class FakeProcesses:
    """Spawns fakes by a plan and routes group signals to them (``Children``'s injections).

    Args:
        plan: per spawn, in order, the keyword arguments of its :class:`FakeProcess`
            (``honours``, ``exited``); spawns beyond the plan get the defaults.
    """

    def __init__(self, plan: Sequence[dict[str, Any]] = ()) -> None:
        self.plan = list(plan)
        self.spawned: list[FakeProcess] = []
        #: ``(pid, signal)`` of every group signal, in order.
        self.group_signals: list[tuple[int, int]] = []

    def spawn(self, argv: Sequence[str], **kwargs: Any) -> FakeProcess:
        """Start a fake (``Children(spawn=...)``)."""
        n = len(self.spawned)
        proc = FakeProcess(1000 + n, argv, **(self.plan[n] if n < len(self.plan) else {}))
        proc.spawn_kwargs = kwargs
        self.spawned.append(proc)
        return proc

    def signal_group(self, pid: int, sig: int) -> None:
        """Deliver ``sig`` to the fake with ``pid`` (``Children(signal_group=...)``)."""
        self.group_signals.append((pid, sig))
        for proc in self.spawned:
            if proc.pid == pid:
                proc.deliver(sig)
                return
        raise ProcessLookupError(pid)
