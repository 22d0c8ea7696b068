"""``rovapp status``: ask the running service what it is doing."""

from __future__ import annotations

import argparse
import json
import socket
import sys
from pathlib import Path
from typing import Any

from rovapp.commands._common import add_socket_arguments

__all__ = ["ask_service", "query_status", "register", "run"]


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the ``status`` command."""
    parser = sub.add_parser(
        "status",
        help="show the running service's mode, behaviours, mission and sensor health",
        description="Ask the running rovapp service over its unix socket (in its runtime "
        "directory, owner-only: run as the service user or with sudo) for mode, armed state, "
        "active behaviours and activations, mission progress, each sensor's health and the "
        "rovapp version the service runs. Exit 1 if no service answers.",
    )
    add_socket_arguments(parser, timeout_s=3.0, why="")
    parser.set_defaults(handler=run)


def query_status(
    path: Path, timeout: float = 3.0, request: dict[str, Any] | None = None
) -> dict[str, Any]:
    """Send one request (default: status) to the socket at ``path`` and return the answer.

    Raises:
        OSError: nothing listens there (or it is not ours to ask).
        ValueError: the answer is not JSON.
    """
    line = json.dumps(request or {"request": "status"}).encode() + b"\n"
    with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as sock:
        sock.settimeout(timeout)
        sock.connect(str(path))
        sock.sendall(line)
        chunks = []
        while chunk := sock.recv(65536):
            chunks.append(chunk)
    answer = json.loads(b"".join(chunks))
    if not isinstance(answer, dict):
        msg = "status answer is not a JSON object"
        raise ValueError(msg)
    return answer


def ask_service(
    socket_path: Path | None, timeout: float, request: dict[str, Any] | None = None
) -> dict[str, Any] | None:
    """The first answer from the given socket or the usual places; ``None`` (said why) if none."""
    from rovapp.ops.status import socket_candidates

    paths = [socket_path] if socket_path is not None else socket_candidates()
    problems = []
    for path in paths:
        try:
            return query_status(path, timeout, request)
        except PermissionError:
            problems.append(f"{path}: permission denied (run as the rovapp user or with sudo)")
        except (OSError, ValueError) as exc:
            if socket_path is not None or path.exists():
                problems.append(f"{path}: {exc}")
    tried = "; ".join(problems) or "no status socket found at " + ", ".join(map(str, paths))
    print(f"rovapp: no running service answered: {tried}", file=sys.stderr)
    return None


def run(args: argparse.Namespace) -> int:
    """Print the status (text or JSON); 1 when no service answers."""
    from rovapp.ops.status import format_status

    answer = ask_service(args.socket, args.timeout)
    if answer is None:
        return 1
    if args.json:
        json.dump(answer, sys.stdout, indent=2, sort_keys=True)
        print()
    else:
        sys.stdout.write(format_status(answer))
    return 0 if "error" not in answer else 1
