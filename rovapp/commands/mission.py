"""``rovapp mission start|pause|resume|abort|stop|pilot``: operator commands to the service."""

from __future__ import annotations

import argparse
import json
import sys

from rovapp.commands._common import add_socket_arguments

__all__ = ["register", "run"]

_COMMANDS = ("start", "pause", "resume", "abort", "stop", "pilot")


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the ``mission`` command."""
    parser = sub.add_parser(
        "mission",
        help="start, pause, resume, abort or stop the mission of the running service",
        description="Send one operator command to the running rovapp service over its status "
        "socket (owner-only: run as the service user or with sudo); the command is logged "
        "with your uid and recorded. start: the START checks (link, sensors, no failsafe), "
        "then mode, arm and the mission from its first phase; pause: neutral sticks at once, "
        "mission clocks stopped, still armed; resume: carry on (also after the pilot had the "
        "vehicle); abort: the [app] abort reaction (surface, or neutral and disarm); stop: "
        "neutral, disarm, idle; pilot: hand the vehicle to the pilot (rovapp stops sending). "
        "Exit 0 accepted, 1 refused (the reasons are printed) or no service, 2 usage.",
    )
    parser.add_argument("action", choices=_COMMANDS, metavar="COMMAND", help=", ".join(_COMMANDS))
    add_socket_arguments(parser, timeout_s=15.0, why=" (a START waits for the mode and arm ACKs)")
    parser.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    """Send the command and print the answer; 0 accepted, 1 refused or no service."""
    from rovapp.commands.status import ask_service

    request = {"request": "command", "command": args.action}
    answer = ask_service(args.socket, args.timeout, request)
    if answer is None:
        return 1
    if args.json:
        json.dump(answer, sys.stdout, indent=2, sort_keys=True)
        print()
    elif "error" in answer:
        print(f"rovapp: {answer['error']}", file=sys.stderr)
    else:
        verdict = "accepted" if answer.get("accepted") else "refused"
        print(f"{args.action}: {verdict}; state {answer.get('state')}")
        for reason in answer.get("reasons") or []:
            print(f"  - {reason}")
    return 0 if answer.get("accepted") else 1
