"""The operator HTTP console: a page, a JSON API, live updates, BlueOS/Cockpit metadata.

Routes (docs/console.md):

* ``GET /`` and ``GET /static/<file>``: the page (plain HTML, JS and CSS shipped in the package:
  no build step, no CDN, so it works on a tether without internet);
* ``GET /api/status``: the status snapshot (what ``rovapp status`` shows, with the lifecycle)
  plus the latest sonar sector;
* ``POST /api/mission/<command>``: :meth:`CommandService.submit`; 200 accepted, 409 refused,
  404 unknown command, 401/403 not authorised (:mod:`rovapp.ops.console.auth`);
* ``GET /api/events``: Server-Sent Events: ``status`` (the snapshot, about twice a second and at
  once on a lifecycle change) and ``command`` (each answer published on ``mission.commands``);
* ``GET /register_service`` and ``GET /cockpit_extras.json``: BlueOS and Cockpit integration
  (:mod:`rovapp.ops.console.integrations`).

Each event stream reads its own bounded bus queue and is woken by a bus watch, so a slow
browser only ever holds its own few messages; streams are capped in number and a client that
does not take its bytes within a few seconds is dropped. Nothing here runs in the control path:
the bus never waits for the console.
"""

from __future__ import annotations

import asyncio
import importlib.resources
import json
import re
from collections.abc import Callable
from typing import Any

from aiohttp import web

from rovapp.bus import Bus
from rovapp.clock import Clock
from rovapp.lifecycle.states import Command, CommandService
from rovapp.logs import get_logger
from rovapp.messages import CommandAnswer, Topics
from rovapp.ops.config import ConsoleConfig
from rovapp.ops.console.auth import check_command, load_token
from rovapp.ops.console.integrations import blueos_metadata, cockpit_extras
from rovapp.ops.encoding import to_jsonable

__all__ = ["ConsoleServer"]

#: The page's files: name → content type. Only these are served (no path from the request).
_STATIC = {
    "index.html": "text/html; charset=utf-8",
    "app.js": "text/javascript; charset=utf-8",
    "style.css": "text/css; charset=utf-8",
    "icon.svg": "image/svg+xml",
}
_COMMANDS = frozenset(c.value for c in Command)
_HOST_OK = re.compile(r"^[A-Za-z0-9.\-]+(:\d{1,5})?$|^\[[0-9A-Fa-f:.]+\](:\d{1,5})?$")
#: The page itself: scripts and styles only from here; any site may frame it (Cockpit does).
_PAGE_HEADERS = {
    "Content-Security-Policy": "default-src 'self'; img-src 'self' data:; object-src 'none'",
    "X-Content-Type-Options": "nosniff",
    "Referrer-Policy": "no-referrer",
}
_API_HEADERS = {"Cache-Control": "no-store", "X-Content-Type-Options": "nosniff"}
#: Answers any page may read (Cockpit fetches them from its own origin).
_OPEN_HEADERS = {**_API_HEADERS, "Access-Control-Allow-Origin": "*"}


class ConsoleServer:
    """Service: the operator console over HTTP (``[ops.console]``).

    Args:
        config: the ``[ops.console]`` section.
        commands: the lifecycle's command interface (the only way the console changes anything).
        snapshot: the status snapshot (``StatusServer.snapshot``); its ``lifecycle`` is filled
            in from ``commands.snapshot()`` when missing or ``None``.
        bus: the bus (sonar sector, command answers, lifecycle changes).
        clock: the app's clock (event stamps).
        log: a logger (default ``ops.console``).

    Attributes:
        port: the bound TCP port once :meth:`run` has set ``ready`` (``None`` before).
        token_required: whether commands need a bearer token (``token_file`` is set).
        events_period_s: seconds between ``status`` events of a stream.
        max_streams: event streams served at once; one more gets 503.
    """

    name = "ops.console"

    def __init__(
        self,
        config: ConsoleConfig,
        commands: CommandService,
        snapshot: Callable[[], dict[str, Any]],
        bus: Bus,
        clock: Clock,
        log: Any = None,
    ) -> None:
        self.config = config
        self._commands = commands
        self._snapshot = snapshot
        self._bus = bus
        self._clock = clock
        self._log = log if log is not None else get_logger("ops.console")
        self.port: int | None = None
        self.token_required = bool(config.token_file)
        self.events_period_s = 0.5
        self.max_streams = 8
        self.write_timeout_s = 5.0
        self._token: str | None = None
        self._files: dict[str, bytes] = {}
        self._streams: set[asyncio.Event] = set()
        self._closing = False

    # -- assembly -------------------------------------------------------------------------------
    def _app(self) -> web.Application:
        app = web.Application(client_max_size=64 * 1024)
        app.router.add_get("/", self._page)
        app.router.add_get("/static/{name}", self._static)
        app.router.add_get("/api/status", self._status)
        app.router.add_get("/api/events", self._events)
        app.router.add_post("/api/mission/{command}", self._mission)
        app.router.add_route("OPTIONS", "/api/mission/{command}", self._preflight)
        app.router.add_get("/register_service", self._register_service)
        app.router.add_get("/cockpit_extras.json", self._cockpit_extras)
        return app

    def _read_files(self) -> dict[str, bytes]:
        root = importlib.resources.files("rovapp.ops.console").joinpath("static")
        return {name: root.joinpath(name).read_bytes() for name in _STATIC}

    async def run(self, ready: asyncio.Event) -> None:
        """Serve until cancelled; ``ready`` is set once the socket is bound.

        Raises:
            ConsoleTokenError: ``token_file`` is set but unusable (see :func:`load_token`).
            OSError: the address cannot be bound.
        """
        if self.config.token_file:
            self._token = await asyncio.to_thread(load_token, self.config.token_file)
        self._files = await asyncio.to_thread(self._read_files)
        # access_log=None: requests worth a record are logged below, through structlog.
        runner = web.AppRunner(self._app(), access_log=None, shutdown_timeout=1.0)
        await runner.setup()
        try:
            site = web.TCPSite(runner, self.config.host, self.config.port)
            await site.start()
            self.port = int(runner.addresses[0][1])
            self._log.info(
                "console",
                host=self.config.host,
                port=self.port,
                auth="token" if self._token is not None else "loopback",
            )
            ready.set()
            await asyncio.Event().wait()  # serve until cancelled
        finally:
            self._closing = True
            for wake in self._streams:
                wake.set()  # event streams end at once instead of holding the shutdown
            await runner.cleanup()

    # -- helpers --------------------------------------------------------------------------------
    @staticmethod
    def _json(data: Any, status: int = 200, headers: dict[str, str] | None = None) -> web.Response:
        body = json.dumps(to_jsonable(data), allow_nan=False, separators=(",", ":"))
        return web.Response(
            text=body,
            status=status,
            content_type="application/json",
            headers=headers if headers is not None else _API_HEADERS,
        )

    def _base_url(self, request: web.Request) -> str:
        """``http://host:port`` as the client reached us (a malformed Host is not echoed)."""
        host = request.host
        if not _HOST_OK.match(host):
            host = f"{self.config.host}:{self.port}"
        return f"{request.scheme}://{host}"

    def status(self) -> dict[str, Any]:
        """The ``/api/status`` answer: the snapshot, the lifecycle, the latest sonar sector."""
        data = dict(self._snapshot())
        if data.get("lifecycle") is None:  # a snapshot built without the command service
            data["lifecycle"] = self._commands.snapshot()
        scan = self._bus.last(Topics.SONAR)
        data["sonar"] = (
            None
            if scan is None
            else {
                "angles_deg": list(scan.angles_deg),
                "ranges_m": list(scan.ranges_m),
                "age_s": self._bus.age(Topics.SONAR),
            }
        )
        data["console"] = {"auth": "token" if self.token_required else "loopback"}
        return data

    # -- page -----------------------------------------------------------------------------------
    async def _page(self, request: web.Request) -> web.Response:
        return web.Response(
            body=self._files["index.html"], content_type="text/html", headers=_PAGE_HEADERS
        )

    async def _static(self, request: web.Request) -> web.Response:
        name = request.match_info["name"]
        if name not in _STATIC:
            raise web.HTTPNotFound
        return web.Response(
            body=self._files[name],
            headers={**_PAGE_HEADERS, "Content-Type": _STATIC[name]},
        )

    # -- API ------------------------------------------------------------------------------------
    async def _status(self, request: web.Request) -> web.Response:
        return self._json(self.status())

    async def _mission(self, request: web.Request) -> web.Response:
        command = request.match_info["command"]
        remote = request.remote
        verdict = check_command(
            self._token,
            request.headers.get("Authorization"),
            remote,
            request.headers.get("Host"),
            request.headers.get("Origin"),
        )
        headers = _OPEN_HEADERS if self.token_required else _API_HEADERS
        if not verdict.allowed:
            self._log.warning(
                "console_command_refused",
                remote=remote,
                command=command,
                status=verdict.status,
                reason=verdict.reason,
            )
            extra = {"WWW-Authenticate": 'Bearer realm="rovapp"'} if verdict.status == 401 else {}
            return self._json(
                {"error": verdict.reason, "auth": "token" if self.token_required else "loopback"},
                verdict.status,
                {**headers, **extra},
            )
        if command not in _COMMANDS:
            return self._json(
                {"error": f"unknown command {command!r}", "commands": sorted(_COMMANDS)},
                404,
                headers,
            )
        answer = await self._commands.submit(command, who=f"http {remote}")
        self._log.info(
            "console_command",
            remote=remote,
            command=command,
            accepted=answer.accepted,
            state=answer.state,
            reasons=list(answer.reasons),
        )
        return self._json(answer, 200 if answer.accepted else 409, headers)

    async def _preflight(self, request: web.Request) -> web.Response:
        """CORS preflight of a command from Cockpit (another origin): only with a token."""
        if not self.token_required:
            return web.Response(status=403)
        return web.Response(
            status=204,
            headers={
                "Access-Control-Allow-Origin": "*",
                "Access-Control-Allow-Methods": "POST",
                "Access-Control-Allow-Headers": "Authorization, Content-Type",
                "Access-Control-Max-Age": "600",
            },
        )

    async def _register_service(self, request: web.Request) -> web.Response:
        return self._json(blueos_metadata(self._base_url(request)), headers=_OPEN_HEADERS)

    async def _cockpit_extras(self, request: web.Request) -> web.Response:
        extras = cockpit_extras(self._base_url(request), self.token_required)
        return self._json(extras, headers=_OPEN_HEADERS)

    # -- live updates ---------------------------------------------------------------------------
    async def _send(self, response: web.StreamResponse, event: str, data: Any) -> None:
        payload = json.dumps(to_jsonable(data), allow_nan=False, separators=(",", ":"))
        async with asyncio.timeout(self.write_timeout_s):  # a stuck client is dropped
            await response.write(f"event: {event}\ndata: {payload}\n\n".encode())

    async def _events(self, request: web.Request) -> web.StreamResponse:
        if len(self._streams) >= self.max_streams or self._closing:
            return self._json({"error": "too many event streams"}, 503)
        wake = asyncio.Event()
        self._streams.add(wake)
        name = f"ops.console.events.{request.remote}"
        answers = self._bus.queue(Topics.COMMANDS, name, maxsize=16)
        lifecycle = self._bus.latest(Topics.LIFECYCLE, name)
        watch = self._bus.watch([Topics.COMMANDS.name, Topics.LIFECYCLE.name], wake.set)
        response = web.StreamResponse(
            headers={
                "Content-Type": "text/event-stream",
                "Cache-Control": "no-store",
                "X-Accel-Buffering": "no",  # a proxy in front (BlueOS' nginx) must not buffer
            }
        )
        loop = asyncio.get_running_loop()
        try:
            await response.prepare(request)
            await self._send(response, "status", self.status())
            due = loop.time() + self.events_period_s
            while not self._closing:
                try:
                    async with asyncio.timeout_at(due):
                        await wake.wait()
                except TimeoutError:
                    pass
                wake.clear()
                answer: CommandAnswer | None
                while (answer := answers.poll()) is not None:
                    await self._send(response, "command", answer)
                changed = lifecycle.poll() is not None
                if (changed or loop.time() >= due) and not self._closing:
                    await self._send(response, "status", self.status())
                    due = loop.time() + self.events_period_s
        except (ConnectionError, TimeoutError):
            pass  # the browser went away or stopped reading: this stream ends
        finally:
            watch.close()
            answers.close()
            lifecycle.close()
            self._streams.discard(wake)
        return response
