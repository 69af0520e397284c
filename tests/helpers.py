"""Real parts for end-to-end tests: a pseudo-terminal device, the daemon process, a ground station.

Nothing here is a mock. ``PtyDevice`` is a real pseudo-terminal whose slave end the daemon opens
as its serial port; ``Daemon`` is the real ``navbridge`` process; ``ground_station`` is pymavlink
listening on a real UDP socket.
"""

from __future__ import annotations

import asyncio
import contextlib
import dataclasses
import http.client
import math
import os
import re
import select
import signal
import socket
import subprocess
import sys
import termios
import threading
import time
import tty
from collections.abc import AsyncIterator, Callable, Iterable, Sequence
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

os.environ.setdefault("MAVLINK20", "1")

from prometheus_client.parser import text_string_to_metric_families
from pymavlink import mavutil
from uart import misread

from navbridge.adapters.serial import SerialPort
from navbridge.bench.background import Background
from navbridge.bench.children import stop_child, then_die_with_parent
from navbridge.bench.half_open import PARTIAL_HEAD, begin_connections
from navbridge.config import Config, DeviceConfig, MavlinkConfig, RatesConfig, core_settings
from navbridge.core.commands import CommandHandler
from navbridge.core.magcal import MagCalMachine
from navbridge.core.params import bridge_params
from navbridge.core.settings import CoreSettings
from navbridge.core.stream_control import StreamControl
from navbridge.core.translate import Translator
from navbridge.mavlink.authority import Authority
from navbridge.mavlink.dialect import MAVLinkMessage, mavlink, message_of
from navbridge.mavlink.signing import SignedParser, SigningState
from navbridge.nav.decoder import DecoderStats, FrameDecoder
from navbridge.nav.encoder import encode_nav_frame
from navbridge.nav.frames import NAV_FRAME_ID, NAV_LENGTH_DEFAULT, NavFrame
from navbridge.sim.device import hover_base
from navbridge.sim.samples import LEVEL_FLIGHT

REPO = Path(__file__).resolve().parent.parent

# A frame of plausible values: level flight near Zürich with a 3D fix, GPS week 2345 (mod 1024).
BASE_FRAME = LEVEL_FLIGHT


def core(mavlink: Any = None, device: Any = None, magcal: Any = None) -> CoreSettings:
    """The core's settings (as the daemon makes them) of a configuration with these sections."""
    sections = {"mavlink": mavlink, "device": device, "magcal": magcal}
    return core_settings(Config(**{k: v for k, v in sections.items() if v is not None}))


def nav_frame(**changes: Any) -> NavFrame:
    return dataclasses.replace(BASE_FRAME, **changes)


def nav_bytes(length: int = 122, **changes: Any) -> bytes:
    return encode_nav_frame(nav_frame(**changes), length)


class PtyDevice:
    """A NAV device on a real pseudo-terminal; the daemon opens ``path`` (a stable symlink)."""

    def __init__(self, link: Path) -> None:
        self.link = link
        self.master: int | None = None
        self.slave: int | None = None
        self.received = bytearray()
        self.plug()

    def plug(self, speed: int | None = None) -> None:
        """A new pty behind the link; ``speed``: a termios B* constant to set before linking."""
        master, slave = os.openpty()
        tty.setraw(slave)
        if speed is not None:
            attrs = termios.tcgetattr(slave)
            attrs[4] = attrs[5] = speed
            termios.tcsetattr(slave, termios.TCSANOW, attrs)
        os.set_blocking(master, False)
        self.master, self.slave = master, slave
        tmp = self.link.with_name(self.link.name + ".new")
        tmp.unlink(missing_ok=True)
        tmp.symlink_to(os.ttyname(slave))
        tmp.replace(self.link)

    def unplug(self) -> None:
        """Close both ends, as a USB adapter pulled out: the daemon's reads fail, and the link
        goes as udev removes a by-id link. A link left behind would name a pty number that the
        kernel gives to the next pty opened on the machine, another test's or another
        program's, and the daemon retrying the path would open that one."""
        self.link.unlink(missing_ok=True)
        for fd in (self.master, self.slave):
            if fd is not None:
                os.close(fd)
        self.master = self.slave = None

    @property
    def path(self) -> str:
        return str(self.link)

    def write(self, data: bytes, timeout: float = 10.0) -> None:
        """Write all of ``data``; an AssertionError when nobody reads the port for ``timeout``
        seconds (a daemon that exited), rather than a test that waits forever."""
        assert self.master is not None
        view = memoryview(data)
        deadline = time.monotonic() + timeout
        while view:
            try:
                n = os.write(self.master, view)
            except BlockingIOError:
                if time.monotonic() > deadline:
                    raise AssertionError(f"nobody read the device for {timeout} s") from None
                time.sleep(0.001)
                continue
            view = view[n:]

    def read_available(self) -> bytes:
        """Bytes the daemon wrote to the device since the last call."""
        out = bytearray()
        while self.master is not None:
            try:
                chunk = os.read(self.master, 4096)
            except (BlockingIOError, OSError):
                break
            if not chunk:
                break
            out += chunk
        self.received += out
        return bytes(out)

    def close(self) -> None:
        self.unplug()


class Streamer(Background):
    """Writes frames of the given values into a device at ``rate`` Hz from a thread.

    ``with Streamer(device, roll=0.1): ...`` keeps the device alive (not silent) meanwhile.
    """

    def __init__(self, device: PtyDevice, rate: float = 50.0, length: int = 122, **fields: Any):
        super().__init__()
        self.device = device
        self.period = 1.0 / rate
        self.frame = nav_bytes(length, **fields)

    def _run(self) -> None:
        while not self._stop.is_set():
            with contextlib.suppress(OSError, AssertionError):
                self.device.write(self.frame)
            self._stop.wait(self.period)


class NullModem:
    """Two pseudo-terminals joined as by a null-modem cable: what one end's port is written is
    read at the other's. ``a`` and ``b`` are PtyDevices, whose links are the ports to open; a
    thread carries the bytes between their masters, and an end unplugged (:meth:`unplug`) and
    plugged again (a new pty behind its link) is carried from then on."""

    def __init__(self, directory: Path, a: str = "line-a", b: str = "line-b") -> None:
        self.a = PtyDevice(directory / a)
        self.b = PtyDevice(directory / b)
        self._lock = threading.Lock()  # the masters change only between two carries
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def unplug(self, end: PtyDevice) -> None:
        """Both of ``end``'s sides closed, and its link gone with them, as a USB adapter's
        by-id link goes: a daemon's retries must not open the pty that takes its number next
        (another program's, on a busy machine)."""
        with self._lock:
            end.unplug()
            end.link.unlink(missing_ok=True)

    def plug(self, end: PtyDevice) -> None:
        with self._lock:
            end.plug()

    def _run(self) -> None:
        while not self._stop.is_set():
            with self._lock:
                ends = {e.master: o for e, o in ((self.a, self.b), (self.b, self.a)) if e.master}
            try:
                ready, _, _ = select.select(list(ends), [], [], 0.05)
            except (OSError, ValueError):  # an end unplugged meanwhile
                continue
            if not ends:
                self._stop.wait(0.05)
            with self._lock:
                for fd in ready:
                    other = ends[fd]
                    if fd not in (self.a.master, self.b.master) or other.master is None:
                        continue  # unplugged meanwhile: what it held is lost, as on a cable
                    try:
                        data = os.read(fd, 4096)
                    except OSError:
                        continue
                    with contextlib.suppress(OSError, AssertionError):
                        other.write(data, timeout=2.0)  # lost when nobody reads the other end

    def close(self) -> None:
        self._stop.set()
        self._thread.join()
        self.a.close()
        self.b.close()


class Daemon:
    """The real navbridge process."""

    def __init__(
        self,
        args: Iterable[str],
        log_path: Path,
        env: dict[str, str] | None = None,
        preexec: Callable[[], None] | None = None,
    ) -> None:
        """``env``: variables set for the daemon on top of this process's environment;
        ``preexec``: run in the daemon's process before it starts (a resource limit, say)."""
        self.log_path = log_path
        self._log = open(log_path, "wb")  # noqa: SIM115
        self.args = [sys.executable, "-m", "navbridge", *args]
        self.proc = subprocess.Popen(
            self.args,
            stdout=self._log,
            stderr=subprocess.STDOUT,
            cwd=REPO,
            env={**os.environ, **(env or {})},
            preexec_fn=then_die_with_parent(preexec),  # it outlives no test run, even a killed one
        )

    @property
    def log(self) -> str:
        if not self._log.closed:
            self._log.flush()
        return self.log_path.read_text(errors="replace")

    def stop(self, sig: int = signal.SIGTERM, timeout: float = 10.0) -> int:
        status = stop_child(self.proc, sig, timeout)
        self._log.close()
        return status


def ground_station() -> tuple[Any, int]:
    """pymavlink listening on a free loopback port: (connection, port)."""
    conn = mavutil.mavlink_connection("udpin:127.0.0.1:0", source_system=255)
    return conn, conn.port.getsockname()[1]


def free_udp_port() -> int:
    """A loopback UDP port free now, for a client that binds it itself (MAVProxy, MAVSDK)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_for(
    gcs: Any,
    type_: str | list[str],
    timeout: float = 10.0,
    condition: Callable[[Any], bool] = lambda m: True,
) -> Any:
    """The next message of ``type_`` satisfying ``condition``, or an AssertionError."""
    deadline = time.monotonic() + timeout
    while True:
        remaining = deadline - time.monotonic()
        if remaining <= 0:
            raise AssertionError(f"no {type_} within {timeout} s")
        msg = gcs.recv_match(type=type_, blocking=True, timeout=min(remaining, 0.5))
        if msg is not None and condition(msg):
            return msg


def wait_for_log(d: Daemon, text: str, timeout: float = 30.0, count: int = 1) -> None:
    """Until ``text`` is in the daemon's log ``count`` times; an AssertionError after
    ``timeout`` s, or as soon as the daemon has exited."""
    deadline = time.monotonic() + timeout
    while d.log.count(text) < count:
        assert d.proc.poll() is None, d.log
        assert time.monotonic() < deadline, f"{text!r} not {count} times in the log:\n{d.log}"
        time.sleep(0.05)


def until_flowing(gcs: Any, device: PtyDevice, timeout: float = 10.0, **fields: Any) -> Any:
    """Write frames until the daemon has opened the port and an ATTITUDE comes back.

    Bytes written before the daemon opens the port are flushed by the open, as on a real UART.
    """
    frame = nav_bytes(**fields)
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        device.write(frame)
        msg = gcs.recv_match(type="ATTITUDE", blocking=True, timeout=0.05)
        if msg is not None:
            return msg
    raise AssertionError(f"no ATTITUDE within {timeout} s of streaming")


def drain(gcs: Any, seconds: float) -> list[Any]:
    """Every message that arrives in the next ``seconds``."""
    out = []
    deadline = time.monotonic() + seconds
    while (remaining := deadline - time.monotonic()) > 0:
        msg = gcs.recv_match(blocking=True, timeout=min(remaining, 0.2))
        if msg is not None and msg.get_type() != "BAD_DATA":
            out.append(msg)
    return out


def latest(messages: list[Any]) -> dict[str, Any]:
    """The last message of each type."""
    return {m.get_type(): m for m in messages}


def isclose(a: float, b: float, tol: float = 1e-6) -> bool:
    return math.isclose(a, b, rel_tol=0, abs_tol=tol)


def tlog_records(path: Path) -> list[bytes]:
    """The MAVLink 2 packets of a tlog, walked record by record (an 8-byte time, one packet);
    the file must end on a whole record."""
    data = path.read_bytes()
    packets, at = [], 0
    while at < len(data):
        start = at + 8
        assert data[start] == 0xFD, f"{path}: no MAVLink 2 packet at byte {start}"
        end = start + 12 + data[start + 1] + (13 if data[start + 2] & 1 else 0)
        assert end <= len(data), f"{path}: the last record is cut ({len(data) - at} bytes)"
        packets.append(data[start:end])
        at = end
    return packets


def read_tlog(path: Path, strict: bool = False) -> list[Any]:
    """Every message of a tlog, through pymavlink's own reader; with ``strict``, none may be
    bad (a file that reads alone), else bad bytes are skipped."""
    log = mavutil.mavlink_connection(str(path), dialect="ardupilotmega")
    out = []
    while (msg := log.recv_match()) is not None:
        if msg.get_type() == "BAD_DATA":
            assert not strict, f"{path}: {msg}"
            continue
        out.append(msg)
    log.close()
    return out


def tlog_parts(path: Path) -> list[Path]:
    """A rotated tlog's files in order: ``path``, ``STEM.1.SUFFIX``, ... with no gap."""
    parts = sorted(
        path.parent.glob(f"{path.stem}*{path.suffix}"),
        key=lambda p: int(p.name[len(path.stem) + 1 : -len(path.suffix)] or 0),
    )
    expected = [path] + [path.with_name(f"{path.stem}.{n}{path.suffix}") for n in range(1, 99)]
    assert parts == expected[: len(parts)], parts
    return parts


# ---------------------------------------------------------------------------------------------
# The command line and the Prometheus endpoint of the real process


def navbridge(
    *args: str, timeout: float = 30, cwd: Path = REPO
) -> subprocess.CompletedProcess[str]:
    """``navbridge *args`` run to its end: its exit status and what it printed. A daemon that
    takes a bad argument for a good one runs on, and the timeout fails the test."""
    return subprocess.run(
        [sys.executable, "-m", "navbridge", *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        cwd=cwd,
    )


def write_config(directory: Path, text: str, name: str = "navbridge.toml") -> Path:
    """A configuration file of ``text`` in ``directory``: its path."""
    path = directory / name
    path.write_text(text)
    return path


def free_tcp_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def http_get(port: int, path: str = "/metrics", method: str = "GET") -> http.client.HTTPResponse:
    conn = http.client.HTTPConnection("127.0.0.1", port, timeout=5)
    conn.request(method, path)
    response = conn.getresponse()
    response.body = response.read()  # type: ignore[attr-defined]
    conn.close()
    return response


def scrape(port: int) -> dict[tuple[str, tuple[tuple[str, str], ...]], float]:
    """Every sample: (name, sorted labels) -> value."""
    response = http_get(port)
    assert response.status == 200
    text = response.body.decode()  # type: ignore[attr-defined]
    return {
        (s.name, tuple(sorted(s.labels.items()))): s.value
        for family in text_string_to_metric_families(text)
        for s in family.samples
    }


def value(samples: dict, name: str, **labels: str) -> float:
    return samples[(name, tuple(sorted(labels.items())))]


def scrape_until(port: int, condition: Callable[[dict], bool], timeout: float = 10.0) -> dict:
    """Scrapes every 0.1 s until ``condition(samples)`` holds, or ``timeout`` s have gone by:
    the last samples either way, for the test's own assertions to judge."""
    deadline = time.monotonic() + timeout
    while True:
        samples = scrape(port)
        if condition(samples) or time.monotonic() > deadline:
            return samples
        time.sleep(0.1)


def wait_for_metrics(port: int, daemon: Any, timeout: float = 20.0) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            http_get(port)
            return
        except OSError:
            assert daemon.proc.poll() is None, daemon.log
            time.sleep(0.1)
    raise AssertionError(f"no metrics endpoint within {timeout} s")


# ---------------------------------------------------------------------------------------------
# The sans-I/O core driven by hand: frames in, MAVLink parsed back as a ground station reads it

BOOT = 1000.0  # the monotonic time the bridge started
UNIX = datetime(2025, 6, 1, 12, tzinfo=UTC).timestamp()  # the host's wall clock
EVERY = math.inf

# A vehicle in Sydney (southern and eastern hemispheres), level, AHRS normal, 3D fix.
DEFAULTS: dict[str, Any] = {f.name: 0 for f in dataclasses.fields(NavFrame)}
DEFAULTS.update(
    state=1,
    lat=-33.8688123,
    lon=151.2093456,
    alt=58.0,
    alt_gps=58.2,
    alt_baro=57.5,
    satellite_num=14,
    hdop=0.8,
    vdop=1.3,
    gps_status=3,
    gps_hh=12,
    gps_mm=0,
    gps_ss=0,
    temperature=21,
    redundancy=0b01_01_01_01,
    GPS0_DT=0.2,
    gps_ms=0,
    gps_day=0,
    gps_week=2369 % 1024,  # 2025-06-01, a Sunday
    ahrs_state=0,
)
DEFAULTS.update(pitch2=None, roll2=None, yaw2=None)


def nav(**fields: Any) -> NavFrame:
    return NavFrame(**{**DEFAULTS, **fields})


def wire(frame: NavFrame, length: int = NAV_LENGTH_DEFAULT) -> NavFrame:
    """``frame`` as a device sends it and the bridge decodes it."""
    decoded = FrameDecoder().feed(encode_nav_frame(frame, length))
    assert len(decoded) == 1
    out = decoded[0]
    assert isinstance(out, NavFrame)
    return out


def translator(identity: str = "vehicle", dual_antenna: bool = False, **rates: float) -> Translator:
    # EVERY (inf) is how the Translator holds "frame"; the configuration takes only the word.
    given = {name: "frame" if hz == EVERY else hz for name, hz in rates.items()}
    cfg = MavlinkConfig(identity=identity, rates=RatesConfig(**given))  # type: ignore[arg-type]
    return Translator(core(cfg, DeviceConfig(dual_antenna=dual_antenna)).translator, BOOT)


def over_the_wire(msgs: Iterable[MAVLinkMessage], system: int = 1, component: int = 1) -> list:
    """``msgs`` packed as MAVLink 2 and parsed back, as a ground station receives them."""
    encoder = mavlink.MAVLink(None, system, component)
    data = b"".join(message_of(m).pack(encoder) for m in msgs)
    parsed = mavlink.MAVLink(None).parse_buffer(data) or []
    assert all(p.get_header().mlen and p.get_srcSystem() == system for p in parsed)
    return parsed


def of_type(msgs: Sequence, name: str) -> list:
    """The messages named ``name``, as pymavlink messages (the builders' Fields built)."""
    return [m for m in map(message_of, msgs) if m.get_type() == name]


def texts(msgs: Sequence) -> list[str]:
    return [m.text for m in of_type(msgs, "STATUSTEXT")]


def stats(decoded: int = 0, dropped: int = 0) -> DecoderStats:
    s = DecoderStats()
    s.frames[NAV_FRAME_ID] = decoded
    s.bad_checksum = dropped
    return s


class Line:
    """A unit at ``device_baud`` sending 10 frames/s, read at whatever rate the watcher says.

    A real FrameDecoder is fed real frames (the rate is right) or the garbage a UART makes of them
    at another rate (tests/uart.py), so the counters a baud watcher sees are the daemon's."""

    def __init__(self, device_baud: int, rate_hz: float = 10.0) -> None:
        self.device_baud = device_baud
        self.rate_hz = rate_hz
        self.decoder = FrameDecoder()
        self.now = 0.0
        self.connected = True

    def step(self, read_baud: int, dt: float = 0.05) -> None:
        """``dt`` seconds of the unit's output as read at ``read_baud``."""
        frames = round(self.rate_hz * dt) or 1
        data = nav_bytes() * frames
        if read_baud != self.device_baud:
            data = misread(data, self.device_baud, read_baud)
        self.decoder.feed(data)
        self.now += dt


# ---------------------------------------------------------------------------------------------
# The MAVLink parts (commands, parameters, streams, signing) driven by hand


def vehicle_parts(cfg: MavlinkConfig | None = None, signed_only: bool = False, sources=()):
    """A translator and the command handler over it, as the bridge wires them."""
    cfg = cfg or MavlinkConfig()
    settings = core(cfg)
    t = Translator(settings.translator, boot_time=0.0)
    magcal = MagCalMachine(settings.magcal)
    params = bridge_params(t, magcal, t.identity)
    streams = StreamControl(t, DecoderStats)
    handler = CommandHandler(1, 1, magcal, params, streams, Authority(sources, signed_only))
    return t, handler


def robust_parser() -> SignedParser:
    """A parser as the bridge's: bad frames come back as BAD_DATA."""
    parser = SignedParser(None)
    parser.robust_parsing = True
    return parser


def received(msg, src=(255, 190), signing: SigningState | None = None, parser=None):
    """``msg`` as a ground station sends it and the bridge's parser reads it."""
    sender = mavlink.MAVLink(None, *src)
    if signing is not None:
        signing.attach(sender)
    data = msg.pack(sender)
    parser = parser or robust_parser()
    out = parser.parse_buffer(data)
    assert out and len(out) == 1
    return out[0]


def command_long(cmd: int, *p: float):
    p7 = [*p, 0, 0, 0, 0, 0, 0, 0][:7]
    return mavlink.MAVLink_command_long_message(1, 1, cmd, 0, *p7)


def ack_of(answer) -> int:
    assert answer.messages[0].get_type() == "COMMAND_ACK"
    return answer.messages[0].result


# A tail-sitter in forward flight, banked: the unit's own base, and the hover base the unit
# reports beside it in 134-byte frames (its axes pitched 90 degrees nose down, as the simulator
# makes it). TAIL_SITTER: both, as NavFrame fields.
PRIMARY = (0.3, 0.1, 1.0)
VERTICAL = hover_base(*PRIMARY)
RATES = (0.01, 0.02, 0.03)  # roll, pitch, yaw rate in the unit's base
TAIL_SITTER = dict(
    roll=PRIMARY[0],
    pitch=PRIMARY[1],
    yaw=PRIMARY[2],
    roll_rate=RATES[0],
    pitch_rate=RATES[1],
    yaw_rate=RATES[2],
    roll2=VERTICAL[0],
    pitch2=VERTICAL[1],
    yaw2=VERTICAL[2],
)


# -- a SerialPort in the test's own event loop ---------------------------------------------


@contextlib.asynccontextmanager
async def running(link: SerialPort, connected: bool = True) -> AsyncIterator[asyncio.Task[None]]:
    """``link.run()`` as a task for the block; entered once the link is up, unless told not to
    wait (``connected=False``); cancelled at its end."""
    task = asyncio.create_task(link.run())
    try:
        if connected:
            assert await until(lambda: link.connected), "the link never connected"
        yield task
    finally:
        task.cancel()
        with contextlib.suppress(asyncio.CancelledError):
            await task


async def until(condition: Callable[[], bool], timeout: float = 5.0) -> bool:
    """Whether ``condition`` came true within ``timeout`` s, the loop running meanwhile."""
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            return False
        await asyncio.sleep(0.005)
    return True


# ---------------------------------------------------------------------------------------------
# HTTP clients that ask badly, slowly or all at once (the web console's and the metrics' ports)


def closed_by_peer(sock: socket.socket, timeout: float) -> bool:
    """Whether the other end closes ``sock`` within ``timeout`` s (what it sent meanwhile is
    read and dropped)."""
    sock.settimeout(timeout)
    deadline = time.monotonic() + timeout
    try:
        while time.monotonic() < deadline:
            if not sock.recv(65536):
                return True
    except TimeoutError:
        return False
    except ConnectionResetError:
        return True
    return False


def open_at_once(port: int, count: int) -> list[socket.socket]:
    """``count`` connections begun at once; every other one sends a head that never ends as
    soon as it is connected. (The kernel may drop some when the daemon's listen queue is full:
    those the daemon never holds.)"""
    sel, socks = begin_connections(port, count)
    deadline = time.monotonic() + 30
    while sel.get_map() and time.monotonic() < deadline:
        for key, _ in sel.select(0.5):
            sel.unregister(key.fileobj)
            if key.data % 2:
                with contextlib.suppress(OSError):  # closed already: over the cap
                    key.fileobj.send(PARTIAL_HEAD % port)  # type: ignore[union-attr]
    sel.close()
    return socks


MALFORMED = {
    "bad request line": b"GET / HTTP/1.1 extra\r\nHost: 127.0.0.1\r\n\r\n",
    "duplicated Host": b"GET / HTTP/1.1\r\nHost: 127.0.0.1\r\nHost: evil.example\r\n\r\n",
    "header too long": b"GET / HTTP/1.1\r\nHost: 127.0.0.1\r\nX-A: " + b"a" * 20000 + b"\r\n\r\n",
    "request line too long": b"GET /" + b"a" * 20000 + b" HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n",
    "too many headers": b"GET / HTTP/1.1\r\nHost: 127.0.0.1\r\n"
    + b"".join(b"X-%d: y\r\n" % i for i in range(300))
    + b"\r\n",
}


# The daemon's own news of the unit, which may come at any moment of a test (the port opening
# late on a busy machine, the periodic summary): not about any request.
_DEVICE_NEWS = re.compile(r"^INFO navbridge(\.serial)?: (connected to |device |serial port )")


def logged_since(daemon: Daemon, logged: int) -> list[str]:
    """The daemon's log lines after the first ``logged``, less its news of the unit: what a
    request could have made it say (any WARNING or ERROR, any traceback, aiohttp's lines)."""
    return [line for line in daemon.log.splitlines()[logged:] if not _DEVICE_NEWS.match(line)]


def assert_malformed_answered_400(port: int, malformed: bytes, good: bytes) -> None:
    """``malformed`` on a new connection, alone and after ``good`` answered 200 on it (kept
    alive): each answered 400 and the connection closed."""
    for first in (b"", good):
        with socket.create_connection(("127.0.0.1", port), timeout=10) as sock:
            if first:
                sock.sendall(first)
                assert read_answer(sock).startswith(b"HTTP/1.1 200")
            sock.sendall(malformed)
            answer = read_answer(sock)
            assert answer.startswith((b"HTTP/1.0 400", b"HTTP/1.1 400")), answer[:300]
            assert sock.recv(1) == b""  # and closed


def read_answer(sock: socket.socket) -> bytes:
    """One HTTP answer (its head and its Content-Length of body) from ``sock``."""
    data = b""
    while b"\r\n\r\n" not in data:
        chunk = sock.recv(65536)
        assert chunk, data
        data += chunk
    head, _, body = data.partition(b"\r\n\r\n")
    length = re.search(rb"(?i)\r\ncontent-length: *(\d+)", head)
    while length and len(body) < int(length.group(1)):
        chunk = sock.recv(65536)
        assert chunk, data
        body += chunk
    return head + b"\r\n\r\n" + body
