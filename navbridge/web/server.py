"""The web console's server (docs/web.md): aiohttp on the bridge's own event loop.

An observer of the core like MQTT: the Bridge hands it the core's events and each read's frames (it
keeps the latest: one assignment per read, nothing more on the serial path); a timer at ``[web]
update_rate`` builds one state (views.py) and offers it to every page. Each page has a bounded queue
of its own, oldest dropped, and a task that writes it: a slow or vanished browser costs its queue
and nothing else. Handlers call the Bridge's existing paths (``calibrate``, ``set_param``, the
capture's ``Recording``) and hold no logic of their own.

Who may ask what (docs/web.md, "Threat model"): a request whose Host is not one of the console's
names is answered 421 before anything else, reads included (the first middleware); commands,
login, logout and the WebSocket need the console's own Origin; commands and the login take JSON
only; commands pass one token bucket for all of them, as MQTT's cmd/magcal does (mqtt/service.py's
CommandLimit); with a password set, commands and the WebSocket need a session.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import math
import time
from collections.abc import Awaitable, Callable
from pathlib import Path
from typing import Any, Protocol

from aiohttp import WSMsgType, web

from navbridge.addresses import parse_listen
from navbridge.capture.recording import CannotRecord, Recorded, Recording
from navbridge.config import WEB_DEFAULT_HOST, WebConfig
from navbridge.config_errors import ConfigError
from navbridge.core.state import CalibrationChanged, Snapshot, TranslatedFrame
from navbridge.log_summary import LogSummary
from navbridge.mavlink.request_limit import COMMAND_BURST, COMMAND_RATE
from navbridge.mqtt.commands import CommandError, magcal_request
from navbridge.mqtt.payloads import last_command, mav_result_name, versions
from navbridge.mqtt.service import CommandLimit
from navbridge.nav.frames import NavFrame
from navbridge.web import connections, downloads, pages, views
from navbridge.web.answers import (
    dumps,
    error,
    foreign,
    host_check,
    json_body,
    not_json,
    security_headers,
    too_many,
)
from navbridge.web.auth import (
    SESSION_COOKIE,
    SESSION_LIFETIME,
    Auth,
    ConsoleNames,
    is_loopback,
)
from navbridge.web.recordings import RecordingsDir

log = logging.getLogger("navbridge.web")

STATIC = Path(__file__).parent / "static"
HEARTBEAT = 10.0  # s: a page that answers no ping for this long is closed
_MAX_BODY = 4096  # bytes of a command's JSON
_SHOWN_HOST = 80  # characters of a refused Host header shown in the log


class Bridged(Recorded, Protocol):
    """What the web console uses of the Bridge."""

    def snapshot(self) -> Snapshot: ...

    def calibrate(self, command: int, params: list[float], source: str) -> int: ...

    def set_param(self, name: str, value: float) -> tuple[float, str | None] | None: ...


def read_password(path: Path) -> str:
    """The first line of ``[web] password_file``; ConfigError when it cannot be read or is
    empty."""
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        reason = getattr(exc, "strerror", None) or exc
        raise ConfigError(f"web.password_file: {path}: cannot read: {reason}") from None
    password = text.splitlines()[0] if text else ""
    if not password:
        raise ConfigError(f"web.password_file: {path}: the first line (the password) is empty")
    return password


class WebConsole:
    def __init__(
        self,
        config: WebConfig,
        bridge: Bridged,
        *,
        state_dir: Path,
        device_id: str,
        clock: Callable[[], float] = time.monotonic,
        wall_clock: Callable[[], float] = time.time,
    ) -> None:
        self.config = config
        self.bridge = bridge
        self.clock = clock
        self.wall_clock = wall_clock
        self.device_id = device_id
        self.versions = versions()
        assert config.listen is not None
        self.host, self.port = parse_listen(config.listen, WEB_DEFAULT_HOST)
        password = None if config.password_file is None else read_password(config.password_file)
        self.auth = Auth(password)
        self.names = ConsoleNames(self.host, config.hostnames)
        # One bucket for every command on the web, whoever sends it: an address is free to
        # invent on loopback.
        self.command_limit = CommandLimit(log, "web console", clock=clock)
        self._misdirected = LogSummary(
            log,
            logging.WARNING,
            lambda count, seconds: (
                f"web console: refused {count} more requests for other hosts in the last "
                f"{seconds:.0f} s"
            ),
            first=1,
            clock=clock,
        )
        self._paused = LogSummary(
            log,
            logging.WARNING,
            lambda count, seconds: (
                f"web console: {count} more logins refused unheard in the last {seconds:.0f} s"
            ),
            first=1,
            clock=clock,
        )
        # Beyond loopback without a password anyone on the network could command: nobody may.
        self.read_only = password is None and not is_loopback(self.host)
        self.recordings = RecordingsDir(config.recordings or state_dir / "recordings")
        self.frame: NavFrame | None = None  # the latest (on_frames)
        self.pages: set[pages.Page] = set()
        self._watched = asyncio.Event()  # set while a page is open: the pushes run
        self.dropped = 0  # by pages since closed
        self.log_ring = pages.LogRing()
        self._started = clock()
        self._last_command: dict[str, Any] | None = None
        self._recording: Recording | None = None
        self._recording_error: str | None = None  # why the last recording stopped, if it failed
        self.downloads = downloads.Downloads()
        self._runner: web.AppRunner | None = None
        self._listener: asyncio.Server | None = None
        self.gate: connections.Gate | None = None
        self.address: tuple[str, int] | None = None

    @classmethod
    def of(cls, bridge: Any) -> WebConsole:
        """The console of a Bridge (daemon.py), as its configuration says."""
        config = bridge.config
        return cls(
            config.web,
            bridge,
            state_dir=config.mavlink.state_dir,
            device_id=config.mqtt.effective_device_id,
            clock=bridge.clock,
            wall_clock=bridge.wall_clock,
        )

    # -- the Bridge's side ----------------------------------------------------------------------

    def on_event(self, event: object) -> None:
        """The core's events, to every page at once; never raises into the Bridge."""
        try:
            if isinstance(event, CalibrationChanged) and event.command is not None:
                answered = last_command(event.command, self.wall_clock())
                if answered is not None:
                    self._last_command = answered
            if self.pages:
                self._offer(dumps(pages.event_message(event)))
        except Exception as exc:
            log.debug("web: event %s not sent: %s", type(event).__name__, exc, exc_info=True)

    def on_frames(self, frames: list[TranslatedFrame], now: float, unix_now: float) -> None:
        """A read's frames: the latest is kept; the pages are sent it on their own timer."""
        self.frame = frames[-1][0]

    # -- the state ------------------------------------------------------------------------------

    def state(self) -> dict[str, Any]:
        """The state object without ``logged_in`` (views.for_page adds it)."""
        recording = self._recording
        names: dict[str, str | None] = {
            "capture": None,
            "tlog": None,
            "error": self._recording_error,
        }
        if recording is not None:
            for path in recording.files():
                kind = views.kind_of(path.name)
                if kind is not None:
                    names[kind] = path.name
        console = views.Console(
            device_id=self.device_id,
            versions=self.versions,
            uptime=self.clock() - self._started,
            last_command=self._last_command,
            recording=names,
            clients=len(self.pages),
            dropped=self.dropped + sum(p.dropped for p in self.pages),
            commands_refused=self.command_limit.refused,
            log=self.log_ring.lines,
            read_only=self.read_only,
            login_required=self.auth.required,
            tile_url=self.config.tile_url,
        )
        return views.state(self.bridge.snapshot(), self.frame, self.wall_clock(), console)

    def _offer(self, text: str) -> None:
        for page in self.pages:
            page.offer(text)

    def push(self) -> None:
        """One state to every page, and the log lines since the last push."""
        new = list(self.log_ring.new)
        self.log_ring.new.clear()
        if not self.pages:
            return
        now = self.clock()
        for page in self.pages:  # a session expired or forgotten: its pages go with it
            if page.session is not None and not self.auth.valid(page.session, now):
                page.end()
        base = self.state()
        texts = {
            logged_in: dumps(views.for_page(base, logged_in))
            for logged_in in {p.logged_in for p in self.pages}
        }
        for line in new:
            self._offer(dumps({"type": "log", "line": line}))
        for page in self.pages:
            page.offer(texts[page.logged_in])

    # -- running --------------------------------------------------------------------------------

    async def open(self) -> None:
        """Listen; OSError when the address cannot be had."""
        app = web.Application(
            client_max_size=_MAX_BODY, middlewares=[host_check(self), security_headers(self)]
        )
        app.add_routes(
            [
                web.get("/", self._index),
                web.get("/api/state", self._get_state),
                web.get("/ws", self._ws),
                web.post("/api/login", self._login),
                web.post("/api/logout", self._logout),
                web.post("/api/calibration", self._command(self._calibration)),
                web.post("/api/recording", self._command(self._record)),
                web.post("/api/rates", self._command(self._rates)),
                web.get("/api/recordings", self._list),
                web.get("/recordings/{name}", self._download),
                web.static("/static", STATIC),
            ]
        )
        runner = web.AppRunner(
            app,
            access_log=None,
            handle_signals=False,
            keepalive_timeout=connections.IDLE_TIMEOUT,
            max_line_size=connections.MAX_LINE,
            max_field_size=connections.MAX_LINE,
            max_headers=connections.MAX_HEADERS,
            logger=connections.ServerLog(logging.getLogger("aiohttp.server")),
            handler_cancellation=True,  # a client gone: its request's work stops with it
            shutdown_timeout=connections.SHUTDOWN_TIMEOUT,
        )
        await runner.setup()
        # Our own listening socket rather than a web.TCPSite: every connection passes the gate
        # (connections.py: a cap and a header deadline) on its way to aiohttp's handler.
        assert runner.server is not None
        self.gate = connections.Gate(runner.server)
        loop = asyncio.get_running_loop()
        try:
            self._listener = await loop.create_server(
                self.gate, self.host, self.port, reuse_address=True, backlog=connections.BACKLOG
            )
        except OSError:
            await runner.cleanup()
            raise
        self._runner = runner
        sockets = self._listener.sockets
        self.address = sockets[0].getsockname()[:2] if sockets else (self.host, self.port)
        logging.getLogger("navbridge").addHandler(self.log_ring)
        if self.read_only:
            log.warning(
                "web console: listening beyond loopback (%s) without web.password_file: "
                "read-only, every command is refused",
                self.host,
            )

    @property
    def url(self) -> str:
        host, port = self.address or (self.host, self.port)
        return f"http://{f'[{host}]' if ':' in host else host}:{port}/"

    async def run(self) -> None:
        """The pushes at update_rate while a page is open, until cancelled: with none open the
        console costs the daemon no wake-up."""
        period = 1.0 / self.config.update_rate
        loop = asyncio.get_running_loop()
        due = loop.time()
        while True:
            if not self._watched.is_set():
                await self._watched.wait()
                self.log_ring.new.clear()  # the first state a page gets has the log in it
                due = loop.time()
            due += period
            await asyncio.sleep(max(0.0, due - loop.time()))
            if loop.time() - due > period:  # a stalled loop: no burst of catching up
                due = loop.time()
            try:
                self.push()
            except Exception as exc:  # never let a page's state stop the bridge
                log.debug("web: state not pushed: %s", exc, exc_info=True)

    async def close(self) -> None:
        logging.getLogger("navbridge").removeHandler(self.log_ring)
        self.command_limit.close()
        for summary in (self._misdirected, self._paused):
            summary.close()
        await self.downloads.close()
        self._stop_recording()
        for page in list(self.pages):
            with contextlib.suppress(Exception):
                await asyncio.wait_for(page.ws.close(), 1.0)
        if self._listener is not None:
            self._listener.close()
            self._listener = None
        if self.gate is not None:
            self.gate.close()
        if self._runner is not None:
            await self._runner.cleanup()
            self._runner = None

    # -- pages ----------------------------------------------------------------------------------

    def _logged_in(self, request: web.Request) -> bool:
        return self.auth.valid(request.cookies.get(SESSION_COOKIE), self.clock())

    def misdirected(self, host: str) -> web.Response:
        """The 421 for a request whose Host is not one of this console's names."""
        shown = host if len(host) <= _SHOWN_HOST else host[:_SHOWN_HOST] + "..."
        self._misdirected.event(
            "web console: refused a request for Host %r: not a name of this console (a name "
            "of its own goes in web.hostnames); the refusals are counted, one line every %.0f s "
            "while they last",
            shown,
            self._misdirected.interval,
        )
        return error(421, "this is not the host the request names (docs/web.md, Threat model)")

    async def _index(self, request: web.Request) -> web.StreamResponse:
        return web.FileResponse(STATIC / "index.html", headers={"Cache-Control": "no-cache"})

    async def _get_state(self, request: web.Request) -> web.Response:
        state = views.for_page(self.state(), self._logged_in(request))
        return web.json_response(state, dumps=dumps)

    async def _ws(self, request: web.Request) -> web.StreamResponse:
        if (refused := foreign(request)) is not None:
            return refused
        logged_in = self._logged_in(request)
        if self.auth.required and not logged_in:
            # Else idle pages that nobody logged in could take every place (max_clients).
            return error(403, "log in first: with a password set, the live view needs it")
        if len(self.pages) >= self.config.max_clients:
            return error(503, f"{self.config.max_clients} pages are open already (max_clients)")
        ws = web.WebSocketResponse(heartbeat=HEARTBEAT, max_msg_size=_MAX_BODY)
        await ws.prepare(request)
        session = request.cookies.get(SESSION_COOKIE) if self.auth.required else None
        page = pages.Page(ws, logged_in, session)
        self.pages.add(page)
        self._watched.set()
        writer = asyncio.create_task(page.write())
        try:
            with contextlib.suppress(Exception):
                page.offer(dumps(views.for_page(self.state(), page.logged_in)))
            async for msg in ws:  # the page says nothing; this sees it go
                if msg.type == WSMsgType.ERROR:
                    break
        finally:
            self.pages.discard(page)
            if not self.pages:
                self._watched.clear()
            self.dropped += page.dropped
            writer.cancel()
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await writer
        return ws

    # -- commands -------------------------------------------------------------------------------

    async def _login(self, request: web.Request) -> web.Response:
        if (refused := foreign(request)) is not None:
            return refused
        if not self.auth.required:
            return error(400, "no password is set (web.password_file)")
        if (refused := not_json(request)) is not None:
            return refused
        body = await json_body(request)
        password = body.get("password") if isinstance(body, dict) else None
        if not isinstance(password, str):
            return error(400, 'expected {"password": "..."}')
        result = self.auth.login(request.remote or "", password, self.clock())
        if result.retry_after > 0:
            seconds = math.ceil(result.retry_after)
            if result.everyone:
                self._paused.event(
                    "web console: logins refused unheard for %d s: more than %g wrong "
                    "passwords from all addresses together; the refusals are counted, one "
                    "line every %.0f s while they last",
                    seconds,
                    self.auth.everyone_burst,
                    self._paused.interval,
                )
                reason = "too many wrong passwords from all addresses"
            else:
                reason = "too many wrong passwords from this address"
            return too_many(f"{reason}: try again in {seconds} s", seconds)
        if not result.ok:
            log.warning("web console: a wrong password from %s", request.remote)
            return error(401, "wrong password")
        response = web.Response(status=204)
        response.set_cookie(
            SESSION_COOKIE,
            result.token or "",
            max_age=int(SESSION_LIFETIME),
            path="/",
            httponly=True,
            samesite="Strict",
        )
        return response

    async def _logout(self, request: web.Request) -> web.Response:
        if (refused := foreign(request)) is not None:
            return refused
        session = request.cookies.get(SESSION_COOKIE)
        self.auth.logout(session)
        for page in self.pages:
            if session is not None and page.session == session:
                page.end()
        response = web.Response(status=204)
        response.del_cookie(SESSION_COOKIE, path="/")
        return response

    def _command(
        self, handler: Callable[[Any], Awaitable[web.Response]]
    ) -> Callable[[web.Request], Awaitable[web.Response]]:
        """``handler`` of a command's JSON body, behind the checks every command passes."""

        async def checked(request: web.Request) -> web.Response:
            if (refused := foreign(request)) is not None:
                return refused
            if (refused := not_json(request)) is not None:
                return refused
            if self.read_only:
                return error(
                    403,
                    "read-only: the console listens beyond loopback without a "
                    "password (web.password_file)",
                )
            if self.auth.required and not self._logged_in(request):
                return error(403, "log in first")
            # Counted only once it would be acted on: a stranger's refused tries spend nothing.
            if not self.command_limit.allow(self.clock()):
                seconds = math.ceil(1.0 / COMMAND_RATE)
                return too_many(
                    f"too many commands: more than {COMMAND_BURST:g} in a row or "
                    f"{COMMAND_RATE:g} per second; try again in {seconds} s",
                    seconds,
                )
            body = await json_body(request)
            if not isinstance(body, dict):
                return error(400, "expected a JSON object")
            return await handler(body)

        return checked

    async def _calibration(self, body: dict[str, Any]) -> web.Response:
        try:
            request = magcal_request(body)
        except CommandError as exc:
            return error(400, str(exc))
        result = self.bridge.calibrate(request.command, list(request.params), "web")
        log.info("web console: magcal %s: %s", request.action, mav_result_name(result))
        return web.json_response({"result": mav_result_name(result)})

    async def _rates(self, body: dict[str, Any]) -> web.Response:
        name, value = body.get("name"), body.get("value")
        rates = self.bridge.snapshot().rates
        if not isinstance(name, str) or name not in rates:  # a list cannot even be looked up
            return error(400, f"{name!r} is not a rate parameter ({', '.join(rates)})")
        if isinstance(value, bool) or not isinstance(value, int | float):
            return error(400, "value: a number of Hz (0 off, -1 every frame)")
        try:
            hz = float(value)
        except OverflowError:  # an integer beyond every float (JSON's have no limit)
            hz = math.inf if value > 0 else -math.inf
        answer = self.bridge.set_param(name, hz)
        assert answer is not None  # every rate is a parameter
        in_force, refused = answer
        # The console's uptime at the change, as the states carry theirs: the page takes no rate
        # from a state made before it (one still queued for the page, or in flight).
        reply: dict[str, Any] = {
            "name": name,
            "value": in_force,
            "accepted": refused is None,
            "uptime": round(self.clock() - self._started, 3),
        }
        if refused is not None:  # the bridge logs it (once, then a count: adapters/health.py)
            reply["error"] = f"{name} = {hz:g}: {refused}"
            return web.json_response(reply, status=400)
        log.info("web console: %s = %g", name, hz)
        return web.json_response(reply)

    async def _record(self, body: dict[str, Any]) -> web.Response:
        action = body.get("action")
        if action == "start":
            if self._recording is not None:
                return error(409, "a recording is under way")
            try:
                self._recording = self.recordings.start(
                    self.bridge, bool(body.get("tlog")), self._recording_failed
                )
            except CannotRecord as exc:
                return error(500, f"cannot record: {exc}")
            self._recording_error = None
            names = [p.name for p in self._recording.files()]
            return web.json_response({"recording": names})
        if action == "stop":
            if self._recording is None:
                return error(409, "no recording is under way")
            names = [p.name for p in self._recording.files()]
            self._stop_recording()
            return web.json_response({"stopped": names})
        return error(400, 'action: "start" or "stop"')

    def _stop_recording(self) -> None:
        recording, self._recording = self._recording, None
        if recording is not None:
            recording.detach(self.bridge)  # the tlog's last bytes, which may fail too
            self._recording_error = recording.failure
            log.info("web console: recording stopped")

    def _recording_failed(self, reason: str) -> None:
        """A file of the recording could not be written (the writer has logged why): the
        recording ends, both files, and the state says so at once. Told from within the
        Bridge's loops over its taps and sinks, which must not change under them: so on the
        event loop's next pass."""
        with contextlib.suppress(RuntimeError):  # no loop: the daemon is gone
            asyncio.get_running_loop().call_soon(self._end_failed)

    def _end_failed(self) -> None:
        recording = self._recording
        if recording is None or recording.failure is None:
            return  # stopped meanwhile
        self._recording = None
        recording.detach(self.bridge)
        self._recording_error = recording.failure
        log.info("web console: recording stopped: a file could not be written")

    # -- recordings -----------------------------------------------------------------------------

    async def _list(self, request: web.Request) -> web.Response:
        return web.json_response(views.recordings(self.recordings.entries()))

    async def _download(self, request: web.Request) -> web.StreamResponse:
        name = request.match_info["name"]
        # Only a name listed in the directory, as a regular file: nothing else can be reached.
        opened = self.recordings.open(name)
        if opened is not None:
            return await self.downloads.send_file(request, opened)
        stem, _, kind = name.rpartition(".")
        capture = None
        if kind in downloads.MADE and views.kind_of(stem) == "capture":
            capture = self.recordings.open(stem)
        if capture is None:
            return error(404, f"no recording {name}")
        return await self.downloads.send_made(request, capture, kind)
