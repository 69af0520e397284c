"""The daemon's process: the simulator, the metrics endpoint and the web console opened around
the Bridge (daemon.py), what start-up says, SIGTERM/SIGINT (a stop, a second one hurries it)
and SIGHUP (reopen the recording files), and what is closed at the end (docs/service.md).
"""

from __future__ import annotations

import asyncio
import contextlib
import errno
import gc
import logging
import os
import signal
import socket
import time
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import TYPE_CHECKING, Any

from navbridge.adapters.loop_errors import summarise_accept_errors
from navbridge.adapters.notify import Notifier
from navbridge.config import Config
from navbridge.daemon import Bridge, StartupError

if TYPE_CHECKING:
    from navbridge.adapters.loop_lag import LoopLag
    from navbridge.adapters.metrics import MetricsServer
    from navbridge.capture.recording import Recording
    from navbridge.capture.replay import Replay
    from navbridge.sim.serve import SimulatorOptions

log = logging.getLogger("navbridge")


async def start_simulator(options: SimulatorOptions) -> tuple[asyncio.Task[None], str]:
    """A simulated device on a new pty, served by a task of its own: (task, the pty's path)."""
    from navbridge.sim.serve import serve_device

    loop = asyncio.get_running_loop()
    ready: asyncio.Future[str] = loop.create_future()
    device = options.device(time.time())
    task = asyncio.create_task(serve_device(options, device, ready.set_result))
    return task, await ready


async def open_metrics(bridge: Bridge) -> MetricsServer | None:
    """The Prometheus endpoint of ``[metrics] listen``, open; None when it is not set."""
    listen = bridge.config.metrics.listen
    if listen is None:
        return None
    # Imported here: prometheus_client is loaded only by those who asked for metrics.
    from navbridge.adapters.metrics import MetricsServer, registry_for

    server = MetricsServer(listen, registry_for(bridge))  # the snapshot, not the bridge
    try:
        await server.open()
    except OSError as exc:
        reason = exc.strerror or exc
        raise StartupError(f"metrics.listen: {listen}: cannot open: {reason}") from None
    log.info("metrics on http://%s:%d/metrics", *(server.address or (server.host, server.port)))
    return server


async def open_web(bridge: Bridge) -> None:
    """The web console's server of ``[web] listen``, open, when it is set."""
    console = bridge.web
    if console is None:
        return
    try:
        await console.open()
    except OSError as exc:
        reason = exc.strerror or exc
        raise StartupError(
            f"web.listen: {bridge.config.web.listen}: cannot open: {reason}"
        ) from None
    host, port = console.address or (console.host, console.port)
    if host in _EVERY_ADDRESS:
        # http://0.0.0.0:PORT/ is no page: the URLs that are, by address (the console answers
        # any of the machine's as reached) and by the names it is told it has.
        urls = ", ".join(_url(h, port) for h in _own_hosts(host, bridge.config.web.hostnames))
        log.info("web console on %s port %d, any address of this machine: %s", host, port, urls)
    else:
        log.info("web console on %s", console.url)
    check_recordings(console.recordings.path)


# A listen host that is every address of the machine (IPv4, IPv6).
_EVERY_ADDRESS = {"0.0.0.0": socket.AF_INET, "::": socket.AF_INET6}
# Documentation addresses (TEST-NET-1, 2001:db8::/32): a UDP socket "connected" to one shows
# which address of the machine its route leaves by, and sends nothing.
_ROUTE_PROBE = {socket.AF_INET: "192.0.2.1", socket.AF_INET6: "2001:db8::1"}
_LOOPBACK = {socket.AF_INET: "127.0.0.1", socket.AF_INET6: "::1"}


def _own_hosts(listen: str, hostnames: Iterable[str]) -> list[str]:
    """Loopback, the address the machine's default route leaves by (when it has one), and the
    names of ``[web] hostnames``: hosts a browser may open a console on ``listen`` by."""
    family = _EVERY_ADDRESS[listen]
    hosts = [_LOOPBACK[family]]
    with socket.socket(family, socket.SOCK_DGRAM) as probe:
        try:
            probe.connect((_ROUTE_PROBE[family], 9))
            routed = probe.getsockname()[0]
        except OSError:  # no route beyond the machine
            routed = None
    if routed is not None and routed not in hosts and not routed.startswith("127."):
        hosts.append(routed)
    hosts.extend(hostnames)
    return hosts


def _url(host: str, port: int) -> str:
    return f"http://{f'[{host}]' if ':' in host else host}:{port}/"


def check_recordings(path: Path) -> None:
    """Say where the page's recordings go and, once, now, when they cannot go there: the page's
    Start recording would fail with nothing in the log to say why. Nothing is made: the
    directory is made by the first recording, as ever."""
    log.info("web console recordings in %s", path)
    problem = _cannot_write(path)
    if problem is not None:
        log.warning(
            "web console recordings: %s: %s; the page cannot record (set [web] recordings, "
            "or --state-dir)",
            path,
            problem,
        )


def _cannot_write(path: Path) -> str | None:
    """Why files cannot be made in ``path`` (made first if need be), as far as its first part
    that is there tells; None when they can."""
    there = path
    try:
        while not there.exists() and there != there.parent:
            there = there.parent
        is_dir = there.is_dir()
    except OSError as exc:  # a part of it not searchable
        return f"cannot look: {exc.strerror or exc}"
    what = "cannot write" if there == path else f"cannot create (in {there})"
    if not is_dir:
        return f"{what}: {os.strerror(errno.ENOTDIR)}"
    if os.access(there, os.W_OK | os.X_OK):
        return None
    read_only = os.statvfs(there).f_flag & os.ST_RDONLY
    return f"{what}: {os.strerror(errno.EROFS if read_only else errno.EACCES)}"


async def run_daemon(
    config: Config,
    simulate: SimulatorOptions | None = None,
    recording: Recording | None = None,
    replay: Replay | None = None,
    loop_lag: LoopLag | None = None,
) -> int:
    """The whole daemon until SIGTERM/SIGINT; returns the exit status: 0, or 128 + the
    signal when a second one cut the stop short. SIGHUP reloads (:func:`_reload`).

    ``simulate``: options for a built-in simulated device (navbridge.sim.serve), which then
    takes the place of the serial port, on a real pseudo-terminal. ``recording``: the capture
    and tlog to write (navbridge.capture.recording). ``replay``: a capture as the serial source
    (navbridge.capture.replay), which stops the daemon when it ends. ``loop_lag``: the measure
    of the loop this runs on (adapters/loop_lag.py), reported in the snapshot.
    """
    loop = asyncio.get_running_loop()
    accept_errors = summarise_accept_errors(loop)  # one line per interval, not a traceback each
    notifier = Notifier()
    signals = _Signals(loop, notifier, recording)

    sim_task: asyncio.Task | None = None
    if simulate is not None:
        sim_task, port = await start_simulator(simulate)
        config = config.model_copy(
            update={"serial": config.serial.model_copy(update={"port": port})}
        )
        log.info("simulated NAV device on %s: %s", port, simulate.vehicle_text())

    if replay is not None:
        replay.on_end = signals.stop.set
    bridge = Bridge(config, source=replay)
    bridge.loop_lag = loop_lag
    if recording is not None:
        recording.attach(bridge)
    signals.reload_with(bridge)
    metrics: MetricsServer | None = None
    try:
        await bridge.open_endpoints()
        metrics = await open_metrics(bridge)
        await open_web(bridge)
        _say_up(bridge, config)
        # What start-up built (pymavlink's dialect, pydantic's models: ~40k objects) lives as
        # long as the daemon: out of the collector's sight, a full collection takes microseconds
        # instead of stalling a frame for milliseconds.
        gc.freeze()
        if loop_lag is not None:
            loop_lag.started()  # the longest pass from now on: the bridge's, not start-up's
        notifier.ready(bridge.status_text())
        await bridge.run(signals.stop, notifier, signals.hurry)
    finally:
        # Stopped: a signal from now on has nothing left to do.
        for sig in _SIGNALS:
            signal.signal(sig, signal.SIG_IGN)
        if metrics is not None:
            await metrics.close()
        if bridge.web is not None:
            await bridge.web.close()
        bridge.close()
        if recording is not None:
            recording.close()
        notifier.close()
        accept_errors.close()
        if sim_task is not None:
            sim_task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await sim_task
        signals.close()
    log.info("navbridge stopped")
    return signals.status


class _Signals:
    """SIGTERM and SIGINT: a stop, and a second one hurries it (status 128 + the signal);
    SIGHUP: said and ignored until :meth:`reload_with` gives it a bridge to reload."""

    def __init__(
        self, loop: asyncio.AbstractEventLoop, notifier: Notifier, recording: Recording | None
    ) -> None:
        self._loop = loop
        self._notifier = notifier
        self._recording = recording
        self.stop = asyncio.Event()
        self.hurry = asyncio.Event()
        self.status = 0
        self._slow_stop: asyncio.TimerHandle | None = None
        for sig in (signal.SIGTERM, signal.SIGINT):
            _on_signal(loop, sig, self._on_stop, sig)
        # Until the bridge is built there is nothing to reload: a SIGHUP is said and ignored.
        _on_signal(loop, signal.SIGHUP, log.info, "SIGHUP: starting: nothing to reload yet")

    def reload_with(self, bridge: Bridge) -> None:
        _on_signal(self._loop, signal.SIGHUP, self._on_hangup, bridge)

    def _on_stop(self, sig: signal.Signals) -> None:
        if not self.stop.is_set():
            log.info("%s: stopping", sig.name)
            self.stop.set()
            self._slow_stop = self._loop.call_later(STOP_REPORT, _report_slow_stop)
        elif not self.hurry.is_set():
            # An impatient second Ctrl-C: the stop's waits are cut short, and the status
            # (128 + the signal, as a shell reports one) says the stop was.
            log.warning("%s again: stopping at once", sig.name)
            self.hurry.set()
            self.status = 128 + sig

    def _on_hangup(self, bridge: Bridge) -> None:
        if self.stop.is_set():
            log.info("SIGHUP: stopping: nothing is reloaded")
            return  # the files are being closed, none are to be opened
        self._notifier.notify("RELOADING=1")
        _reload(self._recording)
        self._notifier.ready(bridge.status_text())

    def close(self) -> None:
        if self._slow_stop is not None:
            self._slow_stop.cancel()


def _say_up(bridge: Bridge, config: Config) -> None:
    """What start-up says once everything is open."""
    log.info(
        "navbridge up: %s at %d baud -> %d endpoint(s), system %d component %d (%s)",
        bridge.serial.port,
        bridge.serial.baud,
        len(bridge.endpoints),
        bridge.core.system_id,
        bridge.core.component_id,
        config.mavlink.identity,
    )
    log.info("%s", bridge.core.authority.describe())
    if config.device.attitude_base != "primary":
        log.info(
            "attitude: ATTITUDE reports the %s base, AHRS2 the primary (134-byte frames)",
            config.device.attitude_base,
        )
    if bridge.signing is not None:
        log.info("%s", bridge.signing.describe(config.mavlink))


_SIGNALS = (signal.SIGTERM, signal.SIGINT, signal.SIGHUP)
STOP_REPORT = 5.0  # s into a stop: what it still waits for is said, once
_ASYNCIO = os.path.dirname(asyncio.__file__)


def _report_slow_stop() -> None:
    log.warning("stopping: still waiting after %.0f s for: %s", STOP_REPORT, _waits())


def _waits() -> str:
    """Where each task of the loop waits (its innermost coroutine outside asyncio's own: file,
    line and name): what a stop that takes long is held up by, in one line."""
    places = []
    for task in asyncio.all_tasks():
        frame = None
        coro: Any = task.get_coro()
        while coro is not None and (inner := getattr(coro, "cr_frame", None)) is not None:
            if not inner.f_code.co_filename.startswith(_ASYNCIO):
                frame = inner
            coro = getattr(coro, "cr_await", None)
        if frame is not None:
            code = frame.f_code
            places.append(f"{Path(code.co_filename).name}:{frame.f_lineno} {code.co_name}")
    return ", ".join(sorted(places))


def _on_signal(
    loop: asyncio.AbstractEventLoop, sig: int, callback: Callable[..., object], *args: object
) -> None:
    """``callback(*args)`` on the loop when ``sig`` comes, until run_daemon ignores it.

    Not loop.add_signal_handler: closing the loop closes its wake-up pipe before it puts the
    default actions back, so a signal in between prints a traceback, and one after kills the
    process (SIGTERM, SIGHUP) or raises KeyboardInterrupt wherever it lands (SIGINT)."""

    def handler(_signum: int, _frame: object) -> None:
        if not loop.is_closed():  # a start-up that failed: nothing left to tell
            loop.call_soon_threadsafe(callback, *args)

    signal.signal(sig, handler)


def _reload(recording: Recording | None) -> None:
    """SIGHUP (``systemctl reload``): what can change without a stop, which is the recording
    files; the configuration is read at start only."""
    reopened = recording.reopen() if recording is not None else False
    what = "new recording files" if reopened else "nothing to reload (no [record])"
    log.info("SIGHUP: %s; a changed configuration needs a restart", what)
