"""The web console's cost: the daemon at the device's rate started with ``--web``, first with no
page open, then with pages open (docs/performance.md).

The pages are aiohttp WebSocket clients in a process of their own (``python -m
navbridge.bench.pages URL N``), so that reading them never delays this process's frame writer.
Each connects to /ws with the console's Origin and reads and parses every message, as a
browser's page does. On its stdin and stdout: it prints ``ready`` once every page has had a
state, counts what the pages receive between the lines ``start`` and ``stop``, then prints the
counts as JSON and closes the pages.
"""

from __future__ import annotations

import asyncio
import json
import socket
import subprocess
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import aiohttp

from navbridge.bench.children import die_with_parent
from navbridge.bench.daemon import STARTUP_TIMEOUT, DaemonBench, Step, free_port
from navbridge.config import WebConfig

PAGES = 3


@dataclass
class WebRun:
    """The daemon with ``--web`` and ``pages`` pages open, measured as daemon.run's first step."""

    pages: int
    update_rate: float  # [web] update_rate: the states a page should get per second
    idle_cpu_share: float  # no frames; the pages (if any) open
    peak_rss_mb: float  # VmHWM at the end of the step
    step: Step
    states_per_s: list[float] = field(default_factory=list)  # each page's, over the step
    messages: list[int] = field(default_factory=list)  # each page's: states, events, log lines

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


def wait_listening(port: int, bench: DaemonBench) -> None:
    deadline = time.monotonic() + STARTUP_TIMEOUT
    while True:
        if bench.proc.poll() is not None:
            raise RuntimeError(f"the daemon exited with {bench.proc.returncode}")
        with socket.socket() as s:
            if s.connect_ex(("127.0.0.1", port)) == 0:
                return
        if time.monotonic() > deadline:
            raise RuntimeError(f"the web console did not listen on {port}")
        time.sleep(0.05)


def run(
    workdir: Path,
    rate: float,
    seconds: float,
    idle_seconds: float,
    warmup_seconds: float,
    pages: int = PAGES,
) -> list[WebRun]:
    """One daemon with the console on: idle, warm-up and ``seconds`` at ``rate``, as daemon.run
    does, first with no page open, then again with ``pages`` pages reading it throughout.
    Back to back in one process, so that both meet the machine at about the same moment."""
    workdir.mkdir(parents=True, exist_ok=True)
    port = free_port()
    url = f"http://127.0.0.1:{port}/"
    bench = DaemonBench(workdir, workdir / "daemon.log", ["--web", f"127.0.0.1:{port}"])
    update_rate = WebConfig().update_rate  # the daemon's config leaves [web] as it comes
    child: subprocess.Popen[str] | None = None
    try:
        bench.wait_heartbeat()
        wait_listening(port, bench)
        idle = bench.idle_share(idle_seconds)
        bench.warm_up(rate, warmup_seconds)
        no_page = WebRun(0, update_rate, idle, 0.0, bench.step(rate, seconds))
        no_page.peak_rss_mb, _ = bench.memory()

        child = subprocess.Popen(
            [sys.executable, "-m", "navbridge.bench.pages", url, str(pages)],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            text=True,
            preexec_fn=die_with_parent,
        )
        assert child.stdin is not None and child.stdout is not None
        if child.stdout.readline().strip() != "ready":
            raise RuntimeError("the pages did not open")
        idle = bench.idle_share(idle_seconds)
        bench.warm_up(rate, warmup_seconds)
        tell(child, "start")
        step = bench.step(rate, seconds)
        tell(child, "stop")
        counts = json.loads(child.stdout.readline())
        peak_rss, _ = bench.memory()
    finally:
        if child is not None:
            try:
                child.communicate(timeout=STARTUP_TIMEOUT)
            except subprocess.TimeoutExpired:
                child.kill()
                child.wait()
        status = bench.close()
    if status != 0:
        raise RuntimeError(f"the daemon exited with {status}; see {workdir / 'daemon.log'}")
    if child.returncode != 0:
        raise RuntimeError("the pages failed")
    with_pages = WebRun(
        pages=pages,
        update_rate=update_rate,
        idle_cpu_share=idle,
        peak_rss_mb=peak_rss,
        step=step,
        states_per_s=[n / counts["seconds"] for n in counts["states"]],
        messages=counts["messages"],
    )
    return [no_page, with_pages]


def tell(child: subprocess.Popen[str], line: str) -> None:
    assert child.stdin is not None
    child.stdin.write(line + "\n")
    child.stdin.flush()


# -- the pages' process ---------------------------------------------------------------------------


class Page:
    def __init__(self, ws: Any) -> None:
        self.ws = ws
        self.states = 0
        self.messages = 0
        self.had_state = asyncio.Event()


async def _read(page: Page, counting: list[bool]) -> None:
    async for msg in page.ws:
        if msg.type is not aiohttp.WSMsgType.TEXT:
            break
        is_state = json.loads(msg.data).get("type") == "state"
        if is_state:
            page.had_state.set()
        if counting[0]:
            page.messages += 1
            page.states += is_state


async def _pages(url: str, count: int) -> None:
    loop = asyncio.get_running_loop()

    async def line() -> str:
        # In a thread: the pages go on reading while this waits for the benchmark.
        return (await loop.run_in_executor(None, sys.stdin.readline)).strip()

    counting = [False]  # shared by the readers: whether the measured window is open
    async with aiohttp.ClientSession() as session:
        origin = {"Origin": url.rstrip("/")}
        pages = [Page(await session.ws_connect(url + "ws", headers=origin)) for _ in range(count)]
        readers = [asyncio.create_task(_read(page, counting)) for page in pages]
        await asyncio.wait_for(asyncio.gather(*(p.had_state.wait() for p in pages)), 10.0)
        print("ready", flush=True)
        if await line() != "start":
            raise RuntimeError("expected start")
        counting[0] = True
        began = time.monotonic()
        await line()  # stop
        counting[0] = False
        seconds = time.monotonic() - began
        result = {
            "seconds": seconds,
            "states": [p.states for p in pages],
            "messages": [p.messages for p in pages],
        }
        print(json.dumps(result), flush=True)
        for page in pages:
            await page.ws.close()
        await asyncio.gather(*readers)


def main(argv: list[str]) -> int:
    asyncio.run(_pages(argv[0], int(argv[1])))
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
