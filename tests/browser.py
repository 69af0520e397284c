"""Real parts for the web console's browser tests: the daemon serving its page, a simulated unit
on a pty, and where screenshots go. The browser itself is conftest's ``browser`` fixture.

The browser is Debian's Chromium driven by Playwright (docs/web.md): Playwright's own browser
download cannot reach its server here, so it launches the system's ``chromium``.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import threading
import time
import urllib.error
import urllib.request
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from helpers import REPO, Daemon, PtyDevice, free_tcp_port, ground_station, wait_for, write_config

from navbridge.nav.decoder import FrameDecoder
from navbridge.nav.frames import MagCalAction, NavFrame
from navbridge.sim.calibration import CalibrationTiming
from navbridge.sim.device import SimulatedDevice

# Without the background-networking flags Chromium reaches for Google's hosts at start-up, and
# this machine's closed network refuses those connections, many at a time.
CHROMIUM_ARGS = (
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
)
VIEWPORTS = {
    "laptop": {"viewport": {"width": 1280, "height": 900}},
    "phone": {
        "viewport": {"width": 390, "height": 844},
        "device_scale_factor": 2,
        "is_mobile": True,
        "has_touch": True,
    },
}
SCREENSHOTS = REPO / "docs" / "web"


def chromium() -> str | None:
    """The system Chromium (Debian's ``chromium`` package), or None."""
    return shutil.which("chromium")


def screenshot_path(name: str, tmp_path: Path, docs: bool = True) -> Path:
    """Where the screenshot ``name`` goes: docs/web/ with NAVBRIDGE_SCREENSHOTS=1 (the images
    docs/web.md shows; ``docs=False``: never there), else the test's own directory, so a run
    does not rewrite the docs."""
    keep = docs and os.environ.get("NAVBRIDGE_SCREENSHOTS") == "1"
    where = SCREENSHOTS if keep else tmp_path
    where.mkdir(parents=True, exist_ok=True)
    return where / f"{name}.png"


async def screenshot(
    page: Any, name: str, tmp_path: Path, docs: bool = True, full_page: bool = True
) -> Path:
    """The page (the whole of it, or with ``full_page=False`` what the screen shows), at one
    pixel per CSS pixel."""
    path = screenshot_path(name, tmp_path, docs)
    await page.screenshot(path=str(path), full_page=full_page, scale="css")
    return path


# ---------------------------------------------------------------------------------------------
# A simulated unit on a real pty


class SimulatedPty:
    """The simulator's device (navbridge.sim.device) on a real pseudo-terminal, run by a thread:
    its frames are written to the pty's master side and what the daemon writes back is fed to
    it, so it answers compass calibration commands. ``pty.received`` keeps every byte the daemon
    wrote; ``counters`` the counter of every frame written."""

    def __init__(self, link: Path, cal_duration: float = 4.0, rate: float = 20.0) -> None:
        self.pty = PtyDevice(link)
        self.device = SimulatedDevice(
            rate_hz=rate, calibration=CalibrationTiming(duration=cal_duration)
        )
        self.counters: list[int] = []
        self._written = FrameDecoder()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._t0 = time.monotonic()
        self._thread.start()

    @property
    def path(self) -> str:
        return self.pty.path

    def _run(self) -> None:
        while not self._stop.wait(0.01):
            t = time.monotonic() - self._t0
            out = self.device.advance(t)
            with contextlib.suppress(OSError, AssertionError):  # nobody reading yet
                self.pty.write(out, timeout=1.0)
                self.counters += [f.counter for f in self._written.feed(out) if is_nav(f)]
            self.device.receive(self.pty.read_available(), t)

    def commands(self) -> list[MagCalAction]:
        """The 0xCC commands the device has received."""
        return list(self.device.received_commands)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(5)
        self.pty.close()


def is_nav(frame: object) -> bool:
    return isinstance(frame, NavFrame)


# ---------------------------------------------------------------------------------------------
# The daemon serving the console


@dataclass
class Console:
    """A running daemon with its web console: ``url`` ends in "/"."""

    daemon: Daemon
    url: str
    gcs: Any  # pymavlink, the daemon's --out endpoint
    recordings: Path
    device: SimulatedPty | None = None
    closers: list[Any] = field(default_factory=list)

    def state(self) -> dict[str, Any]:
        """``GET /api/state``, as the page reads it."""
        return get_json(self.url + "api/state")

    def stop(self) -> int:
        code = self.daemon.stop()
        for close in self.closers:
            close()
        return code


def get_json(url: str, timeout: float = 5.0) -> Any:
    with urllib.request.urlopen(url, timeout=timeout) as response:
        return json.load(response)


def start_console(
    tmp: Path,
    *,
    device: SimulatedPty | None = None,
    host: str = "127.0.0.1",
    password: str | None = None,
    web: str = "",
    extra: tuple[str, ...] = (),
) -> Console:
    """``navbridge run --web HOST:PORT`` on ``device`` (a pty), else on the built-in simulator,
    sending MAVLink to a ground station; returned once the page's state has a frame in it.
    ``web``: more lines of the [web] section."""
    port = free_tcp_port()
    recordings = tmp / "recordings"
    config = f'[web]\nrecordings = "{recordings}"\n{web}'
    if password is not None:
        secret = tmp / "web-password"
        secret.write_text(password + "\n")
        config += f'password_file = "{secret}"\n'
    gcs, gcs_port = ground_station()
    source = ["--serial", device.path] if device is not None else ["--simulate"]
    daemon = Daemon(
        ["run", *source, "--config", str(write_config(tmp, config)),
         "--out", f"udp:127.0.0.1:{gcs_port}", "--web", f"{host}:{port}", *extra],
        tmp / "daemon.log",
    )  # fmt: skip
    console = Console(daemon, f"http://127.0.0.1:{port}/", gcs, recordings, device, [gcs.close])
    try:
        wait_for(gcs, "ATTITUDE", timeout=20)  # and the ground station knows the daemon's port
        wait_until(lambda: (console.state() or {}).get("nav") is not None, daemon, "a frame")
    except BaseException:
        console.stop()
        raise
    return console


def wait_until(condition: Any, daemon: Daemon, what: str, timeout: float = 20.0) -> None:
    """Until ``condition()`` holds (connection errors count as not yet), or an AssertionError
    with the daemon's log."""
    deadline = time.monotonic() + timeout
    while True:
        with contextlib.suppress(OSError, urllib.error.URLError, ValueError):
            if condition():
                return
        assert daemon.proc.poll() is None, f"the daemon exited:\n{daemon.log}"
        assert time.monotonic() < deadline, f"no {what} within {timeout} s:\n{daemon.log}"
        time.sleep(0.1)
