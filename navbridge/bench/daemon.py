"""The real daemon on a real pty, with a ground station on real UDP in this process.

One thread does everything on this side: it writes each frame into the pty master on schedule,
and between frames waits on the ground station's socket. Receive times are the kernel's
(SO_TIMESTAMPNS), so this process being busy writing does not add to the latency measured:
latency is from the moment the ``os.write`` that carries a frame's last byte was called to the
moment its ATTITUDE datagram reached the ground station's socket.

The daemon's CPU time is read from /proc/PID/task/*/schedstat (nanoseconds on a CPU, user and
kernel, every thread), not from /proc/PID/stat's 10 ms ticks.
"""

from __future__ import annotations

import contextlib
import itertools
import json
import math
import os
import select
import socket
import struct
import subprocess
import sys
import time
import tty
import urllib.request
from collections.abc import Callable, Iterator, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from prometheus_client.parser import text_string_to_metric_families

from navbridge.bench.children import die_with_parent, stop_child
from navbridge.bench.stream import (
    MSG_ATTITUDE,
    MSG_HEARTBEAT,
    WARMUP_MARK,
    FrameStream,
    attitude_k,
    packets,
)

SO_TIMESTAMPNS = getattr(socket, "SO_TIMESTAMPNS", 35)  # Linux's value; Python lacks the name
_TIMESPEC = struct.Struct("@qq")
RCVBUF = 8 * 1024 * 1024
STARTUP_TIMEOUT = 20.0
DRAIN_TIMEOUT = 1.0  # after a step's last frame, how long to wait for its last ATTITUDE
# A step whose frames the pty took at less than this share of the rate asked for ends the ramp.
KEEPS_UP = 0.9


@dataclass
class Step:
    """One rate: what was sent, what came back, and what it cost the daemon."""

    rate_hz: float
    seconds: float  # from the first write to the last write completed
    achieved_hz: float  # frames the pty took per second
    sent: int
    delivered: int  # distinct frames whose ATTITUDE arrived
    lost: int
    datagrams: int
    packets: int
    cpu_us_per_frame: float
    cpu_share: float  # of one core, over the step
    latency_ms_p50: float
    latency_ms_p99: float
    latency_ms_max: float
    wakeups_per_frame: float = 0.0  # the daemon's voluntary context switches per frame
    gap_ms_max: float = float("nan")  # the longest between two ATTITUDEs' arrivals
    # pymavlink building and packing the same messages in a tight loop, measured in this
    # process just before and just after the step, the quicker of the two: the machine as the
    # step met it (null for the first step).
    baseline_tight_us: float | None = None


@dataclass
class DaemonResult:
    startup_s: float  # process start to the first HEARTBEAT datagram
    idle_cpu_share: float  # no frames: the scheduler's wake-ups alone
    peak_rss_mb: float  # VmHWM at the end
    rss_mb: float  # VmRSS at the end
    steps: list[Step] = field(default_factory=list)
    max_lossless_hz: float = 0.0
    ramp_stopped: str = ""
    pymavlink_rejected: int = 0  # packets of the 200 Hz step that pymavlink refused
    pymavlink_checked: int = 0
    baseline_paced_us: float = 0.0  # core.paced, run beside the first step
    bridge_paced_us: float = 0.0  # core.paced_bridge, likewise
    # Every tight-loop measurement of pymavlink around the ramp's steps, in order.
    tight_samples_us: list[float] = field(default_factory=list)

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


def cpu_ns(pid: int) -> int:
    """Nanoseconds the process's threads have spent on a CPU (user + kernel)."""
    total = 0
    for task in os.listdir(f"/proc/{pid}/task"):
        # A thread that just ended has no file any more.
        with contextlib.suppress(OSError), open(f"/proc/{pid}/task/{task}/schedstat") as f:
            total += int(f.read().split()[0])
    return total


def voluntary_switches(pid: int) -> int:
    """The process's voluntary context switches, every thread: each time one blocked (in
    epoll_wait, mostly) and was woken again."""
    total = 0
    for task in os.listdir(f"/proc/{pid}/task"):
        with contextlib.suppress(OSError), open(f"/proc/{pid}/task/{task}/status") as f:
            for line in f:
                if line.startswith("voluntary_ctxt_switches:"):
                    total += int(line.split()[1])
                    break
    return total


def memory_mb(pid: int) -> tuple[float, float]:
    """(VmHWM, VmRSS) in MB."""
    values = {}
    with open(f"/proc/{pid}/status") as f:
        for line in f:
            key, _, rest = line.partition(":")
            if key in ("VmHWM", "VmRSS"):
                values[key] = int(rest.split()[0]) / 1024.0
    return values["VmHWM"], values["VmRSS"]


class GroundStation:
    """A UDP socket on loopback that timestamps each datagram in the kernel."""

    def __init__(self) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:  # as root past rmem_max; a burst at high rates must not overflow it
            # Linux's, missing from the stub.
            force = socket.SO_RCVBUFFORCE  # type: ignore[attr-defined]
            self.sock.setsockopt(socket.SOL_SOCKET, force, RCVBUF)
        except (OSError, AttributeError):
            self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, RCVBUF)
        self.sock.setsockopt(socket.SOL_SOCKET, SO_TIMESTAMPNS, 1)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.setblocking(False)
        self.port: int = self.sock.getsockname()[1]
        self.kept: list[bytes] | None = None  # datagrams kept for pymavlink's check

    def receive(self) -> Iterator[tuple[bytes, int]]:
        """Every datagram waiting: (bytes, kernel receive time in ns of CLOCK_REALTIME)."""
        while True:
            try:
                data, anc, _, _ = self.sock.recvmsg(65536, 64)
            except BlockingIOError:
                return
            stamp = 0
            for level, kind, payload in anc:
                if level == socket.SOL_SOCKET and kind == SO_TIMESTAMPNS:
                    sec, nsec = _TIMESPEC.unpack_from(payload)
                    stamp = sec * 1_000_000_000 + nsec
            if self.kept is not None:
                self.kept.append(data)
            yield data, stamp or time.time_ns()

    def close(self) -> None:
        self.sock.close()


class Pty:
    """The device side of a pseudo-terminal; the daemon opens ``path``."""

    def __init__(self) -> None:
        self.master, self.slave = os.openpty()
        tty.setraw(self.slave)
        os.set_blocking(self.master, False)
        self.path = os.ttyname(self.slave)

    def close(self) -> None:
        os.close(self.master)
        os.close(self.slave)


def _percentile(sorted_values: Sequence[float], q: float) -> float:
    if not sorted_values:
        return float("nan")
    index = min(len(sorted_values) - 1, max(0, round(q * (len(sorted_values) - 1))))
    return sorted_values[index]


def number(value: float | None, digits: int = 1) -> str:
    """A figure as the tables show it: thousands separated, "n/a" when there is none."""
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "n/a"
    return f"{value:,.{digits}f}"


def free_port() -> int:
    """A TCP port of loopback free now (taken back at once)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class DaemonBench:
    """Start the daemon, measure its start-up and idle cost, then run the rate steps;
    ``extra_args`` go on its command line (``--web``: pages.py), ``serial_extra`` (TOML lines)
    into its ``[serial]`` section; ``daemon_path``, when given, is the daemon's PYTHONPATH:
    which tree's navbridge runs (adapters.py); ``metrics``, its metrics served on a port of
    loopback, for :meth:`loop_wakeups`."""

    def __init__(
        self,
        workdir: Path,
        log: Path,
        extra_args: Sequence[str] = (),
        baud: int = 921600,
        serial_extra: str = "",
        daemon_path: Path | None = None,
        metrics: bool = False,
    ) -> None:
        self.workdir = workdir
        self.log_path = log
        self.pty = Pty()
        self.gcs = GroundStation()
        self.config = config = workdir / "bench.toml"
        config.write_text(
            "summary_interval = 0\n"
            f"[serial]\nport = {self.pty.path!r}\nbaud = {baud}\n{serial_extra}"
            f"[mavlink]\nendpoints = ['udp:127.0.0.1:{self.gcs.port}']\n"
            f"state_dir = {str(workdir)!r}\n"
        )
        self.metrics_port: int | None = None
        if metrics:
            self.metrics_port = free_port()
            extra_args = [*extra_args, "--metrics", f"127.0.0.1:{self.metrics_port}"]
        env = None
        if daemon_path is not None:
            env = {**os.environ, "PYTHONPATH": str(daemon_path)}
        # ``python -m`` puts its working directory before PYTHONPATH: the other tree's, then.
        cwd = daemon_path
        self._log = open(log, "wb")  # noqa: SIM115 (closed in close())
        self._started_ns = time.time_ns()
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "navbridge", "run", "--config", str(config), *extra_args],
            stdout=self._log,
            stderr=subprocess.STDOUT,
            preexec_fn=die_with_parent,
            env=env,
            cwd=cwd,
        )
        self.poller = select.poll()
        self.poller.register(self.gcs.sock, select.POLLIN)
        self._next_k = 0

    # -- start-up ---------------------------------------------------------------------------

    def wait_heartbeat(self) -> float:
        """Seconds from starting the process to its first HEARTBEAT arriving."""
        deadline = time.monotonic() + STARTUP_TIMEOUT
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                raise RuntimeError(f"the daemon exited with {self.proc.returncode}")
            self.poller.poll(100)
            for data, stamp in self.gcs.receive():
                if any(msgid == MSG_HEARTBEAT for msgid, _, _ in packets(data)):
                    return (stamp - self._started_ns) / 1e9
        raise RuntimeError(f"no HEARTBEAT within {STARTUP_TIMEOUT} s")

    def idle_share(self, seconds: float) -> float:
        """CPU share of one core while no frames arrive."""
        pid = self.proc.pid
        before, t0 = cpu_ns(pid), time.monotonic_ns()
        self.pause(seconds)
        return (cpu_ns(pid) - before) / (time.monotonic_ns() - t0)

    def warm_up(self, rate: float, seconds: float) -> None:
        """Stream marked frames until ATTITUDE flows (the port is open), then ``seconds`` more."""
        stream = FrameStream(rate)
        frame = stream.frame(0, WARMUP_MARK)
        deadline = time.monotonic() + STARTUP_TIMEOUT
        flowing_at: float | None = None
        while True:
            now = time.monotonic()
            if flowing_at is not None and now - flowing_at >= seconds:
                return
            if now > deadline:
                raise RuntimeError("no ATTITUDE while warming up")
            self._write_all(frame)
            self.poller.poll(int(1000 / rate))
            for data, _ in self.gcs.receive():
                if flowing_at is None and any(m == MSG_ATTITUDE for m, _, _ in packets(data)):
                    flowing_at = time.monotonic()

    # -- one rate ---------------------------------------------------------------------------

    def fresh_frames(self, rate: float, seconds: float) -> tuple[int, list[bytes]]:
        """``seconds`` of frames at ``rate`` Hz, numbered on from those sent before (each
        frame's number comes back in its ATTITUDE): the first one's number, and the frames."""
        count = max(1, round(rate * seconds))
        first = self._next_k
        self._next_k += count
        return first, FrameStream(rate).frames(first, count)

    def step(self, rate: float, seconds: float, keep: bool = False) -> Step:
        """``seconds`` of frames at ``rate`` Hz; ``keep``: keep the datagrams for pymavlink."""
        first, frames = self.fresh_frames(rate, seconds)
        count = len(frames)
        sizes = [len(f) for f in frames]
        written_ns = [0] * count
        arrived_ns: dict[int, int] = {}
        datagrams = packet_count = 0
        received: list[tuple[bytes, int]] = []
        self.gcs.kept = [] if keep else None

        pid = self.proc.pid
        period_ns = 1e9 / rate
        switches_before = voluntary_switches(pid)
        cpu_before = cpu_ns(pid)
        start_mono = time.monotonic_ns()
        start_wall = time.time_ns()
        next_i = 0  # frames before this are queued for writing
        done_i = 0  # frames before this are written whole
        pending = memoryview(b"")
        pending_ends: list[tuple[int, int]] = []  # (frame index, its end offset in pending)
        pending_pos = 0
        last_write_ns = start_wall
        drain_deadline: int | None = None
        master = self.pty.master
        while True:
            now = time.monotonic_ns()
            if next_i < count and not pending:
                due = min(count, int((now - start_mono) / period_ns) + 1)
                if due > next_i:
                    # Behind schedule: the frames due go out together, as a UART's would.
                    chunk = b"".join(frames[next_i:due])
                    pending = memoryview(chunk)
                    pending_pos = 0
                    offset = 0
                    pending_ends = []
                    for i in range(next_i, due):
                        offset += sizes[i]
                        pending_ends.append((i, offset))
                    next_i = due
            if pending:
                # Stamped before the write: the daemon, on the other core, may have answered
                # before os.write returns here, and a latency is never negative.
                stamp = time.time_ns()
                try:
                    n = os.write(master, pending[pending_pos:])
                except BlockingIOError:
                    n = 0
                if n:
                    pending_pos += n
                    while pending_ends and pending_ends[0][1] <= pending_pos:
                        i, _ = pending_ends.pop(0)
                        written_ns[i] = stamp
                        done_i = i + 1
                    last_write_ns = stamp
                if pending_pos >= len(pending):
                    pending = memoryview(b"")
            if done_i >= count:
                # The drain's clock starts once the backlog kept while writing is parsed.
                if drain_deadline is not None and (
                    len(arrived_ns) >= count or time.monotonic_ns() >= drain_deadline
                ):
                    break
                timeout_ms = 20
            elif pending:
                timeout_ms = 1  # the pty is full: wait for the daemon to read
                self.poller.register(master, select.POLLOUT)
            else:
                next_due = start_mono + next_i * period_ns
                timeout_ms = max(0, int((next_due - time.monotonic_ns()) / 1e6))
            self.poller.poll(timeout_ms)
            if pending:
                with contextlib.suppress(KeyError):
                    self.poller.unregister(master)
            # Kept as they come and parsed once the frames are all written: parsing every
            # packet while writing would make this process, not the daemon, what limits the
            # fastest steps. The kernel's receive stamps make the wait harmless to latency.
            received.extend(self.gcs.receive())
            if done_i >= count:
                for data, stamp in received:
                    datagrams += 1
                    for msgid, offset, length in packets(data):
                        packet_count += 1
                        if msgid == MSG_ATTITUDE:
                            k = int(attitude_k(data, offset, length)) - first
                            if 0 <= k < count and k not in arrived_ns:
                                arrived_ns[k] = stamp
                received.clear()
                if drain_deadline is None:
                    drain_deadline = time.monotonic_ns() + int(DRAIN_TIMEOUT * 1e9)
        cpu = cpu_ns(pid) - cpu_before
        wall = time.monotonic_ns() - start_mono
        switches = voluntary_switches(pid) - switches_before
        latencies = sorted(
            (arrived_ns[i] - written_ns[i]) / 1e6 for i in arrived_ns if written_ns[i]
        )
        arrivals = sorted(arrived_ns.values())
        gaps = [(b - a) / 1e6 for a, b in itertools.pairwise(arrivals)]
        span = max(last_write_ns - start_wall, 1)
        return Step(
            rate_hz=rate,
            seconds=span / 1e9,
            achieved_hz=count / (span / 1e9) if count > 1 else rate,
            sent=count,
            delivered=len(arrived_ns),
            lost=count - len(arrived_ns),
            datagrams=datagrams,
            packets=packet_count,
            cpu_us_per_frame=cpu / 1e3 / count,
            cpu_share=cpu / wall,
            latency_ms_p50=_percentile(latencies, 0.50),
            latency_ms_p99=_percentile(latencies, 0.99),
            latency_ms_max=latencies[-1] if latencies else float("nan"),
            wakeups_per_frame=switches / count,
            gap_ms_max=max(gaps, default=float("nan")),
        )

    def check_with_pymavlink(self) -> tuple[int, int]:
        """(packets checked, refused) of the kept datagrams, parsed by pymavlink with CRCs."""
        from navbridge.mavlink.dialect import mavlink

        kept = self.gcs.kept or []
        self.gcs.kept = None
        checked = refused = 0
        for data in kept:
            parser = mavlink.MAVLink(None)
            parser.robust_parsing = True
            expected = len(packets(data))
            got = [m for m in parser.parse_buffer(data) or [] if m.get_type() != "BAD_DATA"]
            checked += expected
            refused += max(0, expected - len(got))
        return checked, refused

    # -- helpers ----------------------------------------------------------------------------

    def _write_all(self, data: bytes) -> None:
        view = memoryview(data)
        while view:
            try:
                view = view[os.write(self.pty.master, view) :]
            except BlockingIOError:
                time.sleep(0.001)

    def loop_wakeups(self) -> int | None:
        """The daemon's wake-ups so far (its event loop's polls that returned, from its
        metrics): None without ``metrics``, or from a tree that does not count them."""
        if self.metrics_port is None:
            return None
        try:
            url = f"http://127.0.0.1:{self.metrics_port}/metrics"
            with urllib.request.urlopen(url, timeout=5.0) as response:
                text = response.read().decode()
        except OSError:
            return None
        for family in text_string_to_metric_families(text):
            for sample in family.samples:
                if sample.name == "navbridge_loop_wakeups_total":
                    return int(sample.value)
        return None

    def pause(self, seconds: float) -> None:
        """``seconds`` without frames, the datagrams that come meanwhile read and dropped."""
        deadline = time.monotonic() + seconds
        while (left := deadline - time.monotonic()) > 0:
            self.poller.poll(max(1, int(left * 1000)))
            for _ in self.gcs.receive():
                pass

    def memory(self) -> tuple[float, float]:
        return memory_mb(self.proc.pid)

    def close(self) -> int:
        status = stop_child(self.proc)
        self._log.close()
        self.gcs.close()
        self.pty.close()
        return status


def run(
    workdir: Path,
    rate: float,
    seconds: float,
    ramp: list[float],
    ramp_seconds: float,
    idle_seconds: float,
    warmup_seconds: float,
    tight_baseline: Callable[[], float] | None = None,
) -> DaemonResult:
    """The whole daemon measurement: start-up, idle, ``rate`` for ``seconds``, then the ramp;
    ``tight_baseline`` (µs per frame) is measured around each step of the ramp."""
    bench = DaemonBench(workdir, workdir / "daemon.log")
    try:
        startup = bench.wait_heartbeat()
        idle = bench.idle_share(idle_seconds)
        bench.warm_up(rate, warmup_seconds)
        # pymavlink alone, and navbridge's own work alone, at the same rate and at the same
        # time, each in a process of its own: the same machine for all three.
        frames = str(round(rate * seconds))
        paced = {
            kind: subprocess.Popen(
                [sys.executable, "-m", "navbridge.bench.baseline", kind, str(rate), frames],
                stdout=subprocess.PIPE,
                text=True,
                preexec_fn=die_with_parent,
            )
            for kind in ("pymavlink", "bridge")
        }
        for proc in paced.values():
            assert proc.stdout is not None
            proc.stdout.readline()  # "ready": set up, its loop starts now
        main = bench.step(rate, seconds, keep=True)
        paced_us: dict[str, float] = {}
        for kind, proc in paced.items():
            out, _ = proc.communicate(timeout=seconds + STARTUP_TIMEOUT)
            if proc.returncode != 0:
                raise RuntimeError(f"the paced {kind} loop failed")
            paced_us[kind] = json.loads(out)["paced_us"]
        checked, refused = bench.check_with_pymavlink()
        result = DaemonResult(
            startup_s=startup,
            idle_cpu_share=idle,
            peak_rss_mb=0.0,
            rss_mb=0.0,
            steps=[main],
            pymavlink_checked=checked,
            pymavlink_rejected=refused,
            baseline_paced_us=paced_us["pymavlink"],
            bridge_paced_us=paced_us["bridge"],
        )
        result.max_lossless_hz = rate if main.lost == 0 else 0.0
        result.ramp_stopped = f"the ramp ended at its last rate ({ramp[-1]:g} Hz)" if ramp else ""
        for hz in ramp:
            bench.pause(0.2)
            before = tight_baseline() if tight_baseline is not None else None
            step = bench.step(hz, ramp_seconds)
            if tight_baseline is not None and before is not None:
                after = tight_baseline()
                result.tight_samples_us += [before, after]
                # The quicker of just before and just after: a moment the machine was slow
                # never flatters the daemon.
                step.baseline_tight_us = min(before, after)
            result.steps.append(step)
            if step.lost:
                result.ramp_stopped = f"{step.lost} frames lost at {hz:g} Hz"
                break
            if step.achieved_hz < KEEPS_UP * hz:
                result.ramp_stopped = (
                    f"the pty took {step.achieved_hz:,.0f} frames/s of {hz:g} Hz asked"
                )
                result.max_lossless_hz = max(result.max_lossless_hz, step.achieved_hz)
                break
            result.max_lossless_hz = max(result.max_lossless_hz, hz)
        result.peak_rss_mb, result.rss_mb = bench.memory()
    finally:
        status = bench.close()
    if status != 0:
        raise RuntimeError(f"the daemon exited with {status}; see {workdir / 'daemon.log'}")
    return result
