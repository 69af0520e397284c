"""The console's close and its download workers, in process: a real aiohttp server, a real
worker process making the CSV of a real capture, a client (a socket) that reads nothing.

When ``Downloads.close()`` returns, the worker must be dead and reaped: the daemon closes its
event loop next, and a worker's transport still open then is a traceback in the journal
(asyncio's ``BaseSubprocessTransport.__del__``: "Event loop is closed")."""

from __future__ import annotations

import asyncio
import os
import socket
from collections.abc import AsyncIterator
from pathlib import Path

import pytest
from aiohttp import web
from helpers import free_tcp_port

from navbridge.bench.stream import write_capture
from navbridge.web.downloads import Downloads
from navbridge.web.recordings import Opened


async def children_making_csv() -> list[int]:
    """This process's children that are CSV workers, running."""
    pid = os.getpid()
    found = []
    for task in os.listdir(f"/proc/{pid}/task"):
        try:
            children = Path(f"/proc/{pid}/task/{task}/children").read_text().split()
        except OSError:
            continue
        for child in children:
            try:
                cmdline = Path(f"/proc/{child}/cmdline").read_bytes()
            except OSError:
                continue
            if b"navbridge.offline.csv_worker" in cmdline:
                found.append(int(child))
    return found


@pytest.fixture
async def served(tmp_path: Path) -> AsyncIterator[tuple[Downloads, int]]:
    capture = tmp_path / "navbridge-big.capture"
    write_capture(capture, 2.0)
    downloads = Downloads()

    async def csv(request: web.Request) -> web.StreamResponse:
        fd = os.open(capture, os.O_RDONLY)
        opened = Opened(fd, capture.name, os.fstat(fd).st_size)
        return await downloads.send_made(request, opened, "csv")

    app = web.Application()
    app.router.add_get("/csv", csv)
    runner = web.AppRunner(app, shutdown_timeout=1.0)
    await runner.setup()
    port = free_tcp_port()
    await web.TCPSite(runner, "127.0.0.1", port).start()
    try:
        yield downloads, port
    finally:
        await runner.cleanup()


async def held_get(port: int) -> socket.socket:
    """A GET of the CSV whose client reads nothing (its receive buffer small)."""
    sock = socket.socket()
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 16 * 1024)
    sock.setblocking(False)
    await asyncio.get_running_loop().sock_connect(sock, ("127.0.0.1", port))
    sock.sendall(f"GET /csv HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\n\r\n".encode())
    return sock


async def test_close_returns_with_the_worker_killed_and_reaped(
    served: tuple[Downloads, int],
) -> None:
    downloads, port = served
    with await held_get(port):
        for _ in range(400):  # the worker starts, and is soon stalled on its client
            if await children_making_csv():
                break
            await asyncio.sleep(0.025)
        (worker,) = await children_making_csv()
        await downloads.close()
        # Gone, not a zombie (killed but not reaped: its transport still open).
        assert not Path(f"/proc/{worker}").exists(), "the worker outlived the close"


async def test_a_csv_asked_for_once_the_console_closes_is_503_and_starts_no_worker(
    served: tuple[Downloads, int],
) -> None:
    downloads, port = served
    await downloads.close()
    with await held_get(port) as sock:
        loop = asyncio.get_running_loop()
        head = await asyncio.wait_for(loop.sock_recv(sock, 4096), 10.0)
    assert head.startswith(b"HTTP/1.1 503"), head
    assert await children_making_csv() == []
