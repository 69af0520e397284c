"""Downloads of the recordings (``GET /recordings/NAME``, ``NAME.csv``, ``.gpx``, ``.kml``),
none of which may hold the event loop the bridge runs on.

- A file is sent from the descriptor recordings.py opened and checked, as long as it was then,
  64 kB at a time, each read in a thread; a client that takes nothing for ``STALL`` seconds
  is given up.
- A capture's CSV is made by a worker process (``python -m navbridge.offline.csv_worker``, the
  capture on its stdin), whose output is read 64 kB at a time and written on as it comes: the
  daemon holds a chunk or two of it whatever the capture's length, and decoding (numpy, the
  GIL) happens in another process. One at a time: another CSV asked for meanwhile is 429. A
  client that goes away, or takes nothing for ``STALL`` seconds, ends it, and the worker is
  killed. A capture's track (GPX, KML) is made the same way, by
  ``python -m navbridge.offline.track_worker``, one at a time with the CSV.

When the console closes, every download under way ends at once, and its worker is killed and
reaped before the close returns: none outlives the event loop (whose end would find its
transport still open and say so with a traceback).

A response cut short (the client gone, the worker failed) closes its connection: a client sees
an incomplete download, never a shorter file that looks whole.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import os
import sys

from aiohttp import web

from navbridge.web.answers import error
from navbridge.web.recordings import Opened
from navbridge.web.views import made_name

log = logging.getLogger("navbridge.web")

CHUNK = 64 * 1024  # bytes read and written at a time
STALL = 30.0  # s a client may take nothing before its download is given up
_GONE_CHECK = 1.0  # s between looks at the client while waiting for the worker
_REAPED = 2.0  # s the close waits for a killed worker to be reaped (SIGKILL: at once)
# What a capture can be made into, each by a worker process: (command, content type).
MADE = {
    "csv": ((sys.executable, "-m", "navbridge.offline.csv_worker"), "text/csv; charset=utf-8"),
    "gpx": (
        (sys.executable, "-m", "navbridge.offline.track_worker", "gpx"),
        "application/gpx+xml; charset=utf-8",
    ),
    "kml": (
        (sys.executable, "-m", "navbridge.offline.track_worker", "kml"),
        "application/vnd.google-earth.kml+xml; charset=utf-8",
    ),
}
_STDERR_KEPT = 4000  # bytes of the worker's stderr kept, its last line the reason
BUSY = (
    "a CSV or a track is being made for another download: one at a time, try again when it is done"
)


class Downloads:
    """The downloads under way: files, and the CSVs of captures, one at a time, each made by
    a worker process."""

    def __init__(self) -> None:
        self._active: dict[int, web.Request] = {}  # by id(): a Request is not hashable
        self._closing = False
        self._worker: asyncio.subprocess.Process | None = None
        # Set while no CSV or track is being made: no worker started, run or reaped.
        self._idle = asyncio.Event()
        self._idle.set()

    async def close(self) -> None:
        """End every download under way, cut short, kill the worker and wait until it is
        reaped (the console closes): none waits for its client."""
        self._closing = True  # the worker's end is no failure to report
        for request in list(self._active.values()):
            abort(request)
        self._kill()
        # A worker being started now is killed as soon as it is (send_made sees _closing).
        with contextlib.suppress(TimeoutError):
            await asyncio.wait_for(self._idle.wait(), _REAPED)

    def _kill(self) -> None:
        if self._worker is not None and self._worker.returncode is None:
            with contextlib.suppress(ProcessLookupError):
                self._worker.kill()

    async def send_file(self, request: web.Request, opened: Opened) -> web.StreamResponse:
        """The open recording as ``request``'s response. Closes ``opened``."""
        self._active[id(request)] = request
        try:
            return await _send_file(request, opened)
        finally:
            self._active.pop(id(request), None)
            opened.close()

    async def send_made(
        self, request: web.Request, opened: Opened, kind: str
    ) -> web.StreamResponse:
        """The CSV, GPX or KML (``kind``, of MADE) of the open capture as ``request``'s
        response; 429 while another is made, 422 when the capture cannot be decoded (or has
        no track). Closes ``opened``."""
        command, content_type = MADE[kind]
        if kind != "csv":
            command = (*command, opened.name)  # the track's name
        try:
            if not self._idle.is_set():
                response = error(429, BUSY)
                response.headers["Retry-After"] = "5"
                return response
            headers = {
                "Content-Type": content_type,
                "Content-Disposition": f'attachment; filename="{made_name(opened.name, kind)}"',
            }
            if request.method == "HEAD":
                return web.Response(headers=headers)
            if self._closing:
                return error(503, "the console is closing")
            self._idle.clear()  # before the first await: a second request sees it
            try:
                worker = await asyncio.create_subprocess_exec(
                    *command,
                    stdin=opened.fd,
                    stdout=asyncio.subprocess.PIPE,
                    stderr=asyncio.subprocess.PIPE,
                )
            except OSError as exc:
                self._idle.set()
                log.warning(
                    "web console: cannot start the %s decoder: %s",
                    kind.upper(),
                    exc.strerror or exc,
                )
                return error(500, f"cannot start the decoder: {exc.strerror or exc}")
        finally:
            opened.close()  # the worker has its own copy
        self._worker = worker
        self._active[id(request)] = request
        try:
            if self._closing:  # the console closed while the worker started
                abort(request)
                return web.Response()
            return await self._stream(request, worker, opened.name, headers)
        finally:
            self._active.pop(id(request), None)
            self._kill()
            try:
                await worker.wait()
            finally:
                self._worker = None
                self._idle.set()

    async def _stream(
        self,
        request: web.Request,
        worker: asyncio.subprocess.Process,
        name: str,
        headers: dict[str, str],
    ) -> web.StreamResponse:
        assert worker.stdout is not None and worker.stderr is not None
        errors = asyncio.ensure_future(_kept(worker.stderr))
        try:
            chunk = await _read(request, worker.stdout)
            if chunk is None:  # the client went away while the worker started
                abort(request)
                return web.Response()
            if not chunk:  # nothing written: the worker refused the capture (its one line)
                status = await worker.wait()
                reason = _last_line(await errors) or f"the decoder ended with {status}"
                return error(422, f"{name}: {reason}")
            response = web.StreamResponse(headers=headers)
            try:
                await response.prepare(request)
                while chunk:
                    await asyncio.wait_for(response.write(chunk), STALL)
                    chunk = await _read(request, worker.stdout)
                    if chunk is None:
                        raise ConnectionResetError
            except (OSError, TimeoutError):  # the client gone or stalled: the worker is killed
                abort(request)
                return response
            status = await worker.wait()
            if status != 0:
                if not self._closing:
                    reason = _last_line(await errors) or f"the decoder ended with {status}"
                    log.warning("web console: the download made of %s failed: %s", name, reason)
                abort(request)
                return response
            await response.write_eof()
            return response
        finally:
            errors.cancel()


async def _send_file(request: web.Request, opened: Opened) -> web.StreamResponse:
    response = web.StreamResponse(
        headers={
            "Content-Type": "application/octet-stream",
            "Content-Disposition": f'attachment; filename="{opened.name}"',
        }
    )
    response.content_length = opened.size
    loop = asyncio.get_running_loop()
    sent = 0
    try:
        await response.prepare(request)
        if request.method == "HEAD":
            return response
        while sent < opened.size:
            size = min(CHUNK, opened.size - sent)
            chunk = await loop.run_in_executor(None, os.pread, opened.fd, size, sent)
            if not chunk:  # cut short since it was opened
                abort(request)
                return response
            await asyncio.wait_for(response.write(chunk), STALL)
            sent += len(chunk)
    except (OSError, TimeoutError):  # the client gone (ConnectionResetError) or stalled
        abort(request)
    return response


async def _read(request: web.Request, stream: asyncio.StreamReader) -> bytes | None:
    """The worker's next chunk (b"" at its end), or None as soon as the client has gone."""
    read = asyncio.ensure_future(stream.read(CHUNK))
    try:
        while True:
            done, _ = await asyncio.wait({read}, timeout=_GONE_CHECK)
            if done:
                return read.result()
            if _gone(request):
                return None
    finally:
        if not read.done():
            read.cancel()


async def _kept(stream: asyncio.StreamReader) -> bytes:
    """What the worker writes on stderr, its last bytes kept; read to the end so that it can
    never block on a full pipe."""
    kept = b""
    while chunk := await stream.read(4096):
        kept = (kept + chunk)[-_STDERR_KEPT:]
    return kept


def _last_line(text: bytes) -> str:
    """The worker's last line on stderr: its one-line reason (or, were it ever to fail
    unforeseen, its exception's last line and not the traceback above it)."""
    lines = text.decode(errors="replace").strip().splitlines()
    return lines[-1].strip() if lines else ""


def _gone(request: web.Request) -> bool:
    transport = request.transport
    return transport is None or transport.is_closing()


def abort(request: web.Request) -> None:
    """End a response under way by closing its connection."""
    transport = request.transport
    if transport is not None:
        transport.close()
