"""Child processes of a harness run, always stopped: in reverse start order, also on Ctrl-C.

Each child runs in its own session (its own process group), so the terminal's Ctrl-C reaches
only the harness, which then stops the children in its own order: the app first (it sends
neutral and disarms), then the simulator, then the CPU load. A child's group is signalled
only while the child is alive (not yet reaped), so a group id is never reused for someone
else's process. On Linux each child also gets SIGTERM should the harness die without cleaning
up (``PR_SET_PDEATHSIG``).
"""

from __future__ import annotations

import contextlib
import ctypes
import math
import os
import signal
import subprocess
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from types import TracebackType
from typing import IO, Any, Protocol

__all__ = ["Child", "Children", "Pauser", "Process", "Stopped"]


class Process(Protocol):
    """What :class:`Children` needs of a process (``subprocess.Popen`` has it)."""

    @property
    def pid(self) -> int:
        """The process id."""

    def poll(self) -> int | None:
        """The exit status, or ``None`` while it runs."""

    def wait(self, timeout: float | None = None) -> int:
        """Wait for the exit; ``subprocess.TimeoutExpired`` after ``timeout``."""


@dataclass
class Child:
    """One started child: its name (for the report) and the process."""

    name: str
    process: Process


@dataclass(frozen=True)
class Stopped:
    """How a child ended: ``exited`` by itself, ``terminated`` (SIGTERM) or ``killed``."""

    name: str
    how: str
    returncode: int | None


def _parent_death_signal() -> None:  # pragma: no cover - runs in the forked child
    # PR_SET_PDEATHSIG = 1: the kernel sends SIGTERM to this child when its parent exits.
    with contextlib.suppress(OSError, AttributeError):
        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGTERM, 0, 0, 0)


def _spawn(argv: Sequence[str], **kwargs: Any) -> Process:
    preexec = _parent_death_signal if sys.platform.startswith("linux") else None
    return subprocess.Popen(argv, start_new_session=True, preexec_fn=preexec, **kwargs)  # noqa: PLW1509


class Children:
    """The children of one run; a context manager that stops every one on the way out.

    Args:
        term_timeout_s: how long a child may take to exit after SIGTERM before SIGKILL (the
            app's staged shutdown takes up to ~5 s, ``[app.shutdown]``).
        spawn: starts a process (``subprocess.Popen`` in its own session by default).
        signal_group: ``os.killpg``; injected by the tests together with ``spawn``.
    """

    def __init__(
        self,
        term_timeout_s: float = 15.0,
        *,
        spawn: Callable[..., Process] = _spawn,
        signal_group: Callable[[int, int], None] = os.killpg,
    ) -> None:
        self.term_timeout_s = term_timeout_s
        self._spawn = spawn
        self._signal_group = signal_group
        self.children: list[Child] = []
        #: How each child ended, in stop order (filled by :meth:`stop_all`).
        self.stopped: list[Stopped] = []

    def start(
        self,
        name: str,
        argv: Sequence[str],
        *,
        stdout: IO[Any] | int | None = subprocess.DEVNULL,
        stderr: IO[Any] | int | None = subprocess.DEVNULL,
        env: dict[str, str] | None = None,
    ) -> Process:
        """Start ``argv`` as the child ``name``; it is stopped by :meth:`stop_all`."""
        proc = self._spawn(
            list(argv), stdin=subprocess.DEVNULL, stdout=stdout, stderr=stderr, env=env
        )
        self.children.append(Child(name, proc))
        return proc

    def stop(self, child: Child) -> Stopped:
        """SIGTERM ``child``'s group, wait ``term_timeout_s``, then SIGKILL it; reap it.

        SIGCONT follows the SIGTERM: a child stopped on purpose (:class:`Pauser`) handles it.
        """
        proc = child.process
        code = proc.poll()
        if code is not None:
            return Stopped(child.name, "exited", code)
        how = "terminated"
        with contextlib.suppress(ProcessLookupError):
            self._signal_group(proc.pid, signal.SIGTERM)
            self._signal_group(proc.pid, signal.SIGCONT)
        try:
            code = proc.wait(timeout=self.term_timeout_s)
        except subprocess.TimeoutExpired:
            how = "killed"
            with contextlib.suppress(ProcessLookupError):
                self._signal_group(proc.pid, signal.SIGKILL)
            code = proc.wait()
        return Stopped(child.name, how, code)

    def stop_all(self) -> list[Stopped]:
        """Stop every child not yet stopped, the last started first; return how each ended.

        A second Ctrl-C while stopping does not leave the rest running: the remaining
        children are still stopped before it propagates.
        """
        pending: BaseException | None = None
        while self.children:
            child = self.children.pop()
            try:
                self.stopped.append(self.stop(child))
            except KeyboardInterrupt as exc:
                pending = exc
                self.children.append(child)  # not reaped yet: stop it again
        if pending is not None:
            raise pending
        return self.stopped

    def __enter__(self) -> Children:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.stop_all()


class Pauser:
    """Stops one child (SIGSTOP) for ``stop_s`` every ``every_s``: a host that stalls it.

    A busy host delays a process that wants the CPU; the worst of it is a process not run at
    all for a while. This makes that happen on a schedule, to the simulator: its real-time
    loop then catches up in one late frame (``rovapp.sim.runner``). The first stop comes
    ``every_s`` after :meth:`begin`. The caller drives it: :meth:`due` says when to call
    :meth:`step` next; :meth:`resume` continues the child for good.

    Args:
        pid: the child (one of this run's, by its id).
        stop_s: how long each stop lasts.
        every_s: period of the stops (start to start), more than ``stop_s``.
        send: ``os.kill``; injected by the tests.
    """

    def __init__(
        self,
        pid: int,
        stop_s: float,
        every_s: float,
        *,
        send: Callable[[int, int], None] = os.kill,
    ) -> None:
        if not 0 < stop_s < every_s:
            msg = f"a stop of {stop_s} s every {every_s} s: need 0 < stop < period"
            raise ValueError(msg)
        self.pid = pid
        self.stop_s = stop_s
        self.every_s = every_s
        self._send = send
        self._next = math.inf
        self.stopped = False
        #: Stops made so far.
        self.stops = 0

    def begin(self, now: float) -> None:
        """Start the schedule at ``now`` (the first stop is one period later)."""
        self._next = now + self.every_s

    def due(self) -> float:
        """When :meth:`step` has something to do next (``inf``: nothing)."""
        return self._next

    def step(self, now: float) -> None:
        """Stop or continue the child if that is due at ``now``."""
        if now < self._next:
            return
        if self.stopped:
            self._signal(signal.SIGCONT)
            self.stopped = False
            self._next += self.every_s - self.stop_s
        else:
            self._signal(signal.SIGSTOP)
            self.stopped = True
            self.stops += 1
            self._next = now + self.stop_s

    def resume(self) -> None:
        """Continue the child and end the schedule."""
        self._next = math.inf
        if self.stopped:
            self._signal(signal.SIGCONT)
            self.stopped = False

    def _signal(self, sig: int) -> None:
        with contextlib.suppress(ProcessLookupError):
            self._send(self.pid, sig)
