"""Frames delivered into the pty as USB serial adapters hand them to the tty layer (issue 16;
docs/performance.md, "USB serial adapters").

A device sends its frames on a UART at a baud rate; byte ``b`` of frame ``k`` has arrived at the
adapter ``(b + 1) * 10 / baud`` seconds after the frame began (10 bits a byte: start, 8 data,
stop). Each mode is a schedule of writes into the pty master, each write made when the adapter
would hand those bytes to the kernel:

- ``whole``: each frame in one write when its last byte has arrived (the best case: what the
  whole-daemon run of daemon.py does);
- ``cp210x``: CP210x/CH340-like, each frame in ``CP210X_CHUNKS`` chunks, each written when its
  last byte has arrived;
- ``ftdi16``, ``ftdi1``: FTDI-like (FT232R and kin, full speed): the chip sends a 62-byte
  packet as soon as 62 data bytes are buffered, and whatever it holds when its latency timer
  (16 ms by default, 1 ms in low-latency mode) expires; the timer restarts at every transfer,
  and an expiry with nothing buffered sends a status-only packet that ftdi_sio passes no byte
  of to the tty (so it wakes nobody).

The writer hits each time by sleeping until ``SPIN_NS`` before it and spinning the rest, with
the thread's timer slack at its least; its error (how late each write was called) is reported
with the figures. ``python -m navbridge.bench.adapters`` runs these modes alone (``--help``).
"""

from __future__ import annotations

import argparse
import contextlib
import ctypes
import json
import os
import subprocess
import sys
import time
from collections.abc import Iterator
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from navbridge.bench.daemon import (
    DRAIN_TIMEOUT,
    DaemonBench,
    _percentile,
    cpu_ns,
    voluntary_switches,
)
from navbridge.bench.daemon import number as _n
from navbridge.bench.schedules import (
    CP210X_CHUNKS,
    MODES,
    late,
    line_problem,
    schedule,
)
from navbridge.bench.stream import FRAME_LENGTH, MSG_ATTITUDE, attitude_k, packets
from navbridge.nav.framing import BITS_PER_BYTE

DEFAULT_BAUD = 460800
SPIN_NS = 200_000  # the writer spins this last part of each wait: a sleep overshoots
LATE_NS = 100_000  # a write called this late or later counts as late
WRITER_PRIORITY = 10  # SCHED_FIFO's, of 1..99: above every normal task, below the kernel's
EX_CONFIG = 78  # the daemon's exit status for a configuration it rejects
MAX_LATENCY_MS = 20.0
ROUNDS = 5
# Before each stretch, its mode unmeasured for this long: the reader settles to the delivery
# (it learns the frame's length and its fallback's margin in a few frames; the timed reader of
# 5e91470 and before, after waits that found frames short, read per piece for 200 frames, 1 s
# at 200 Hz).
SETTLE_SECONDS = 1.2
# --quick: two rounds, so that the stretches are still added up; a short settle.
QUICK_ROUNDS, QUICK_SETTLE_SECONDS = 2, 0.1
_PR_SET_TIMERSLACK, _PR_GET_TIMERSLACK = 29, 30

# -- one step -----------------------------------------------------------------------------------


@dataclass
class AdapterStep:
    """One delivery mode at one rate: what it cost the daemon and how late frames came back."""

    mode: str
    max_latency_ms: float  # the daemon's [serial] max_latency (0: not set)
    lateness_ms: float  # each write up to this much after its last byte's time (0: on time)
    rate_hz: float
    baud: int
    sent: int
    delivered: int
    lost: int
    writes_per_frame: float
    wakeups_per_frame: float  # the daemon's voluntary context switches, every thread
    # Its event loop's polls that returned (its metrics): None from a tree that has no count.
    loop_wakeups_per_frame: float | None
    cpu_us_per_frame: float
    cpu_share: float
    # From the os.write of the frame's last byte (the daemon's part) to its ATTITUDE.
    latency_ms_p50: float
    latency_ms_p99: float
    latency_ms_max: float
    # From the frame's last byte on the line: the adapter's hold as well.
    line_latency_ms_p50: float
    line_latency_ms_p99: float
    line_latency_ms_max: float
    hold_ms_max: float  # the longest the adapter held a frame's last byte (as written)
    # How late the writer called each os.write against its schedule, and the late ones.
    writer_error_us_p50: float
    writer_error_us_p99: float
    writer_error_us_max: float
    writer_late: int
    writer_realtime: bool  # the writer ran under SCHED_FIFO


def _timer_slack(ns: int) -> int:
    """Set this thread's timer slack (a sleep's allowed overshoot); returns the old one."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        old = libc.prctl(_PR_GET_TIMERSLACK, 0, 0, 0, 0)
        libc.prctl(_PR_SET_TIMERSLACK, ctypes.c_ulong(ns), 0, 0, 0)
        return int(old)
    except (OSError, AttributeError):
        return 0


@contextlib.contextmanager
def _realtime() -> Iterator[bool]:
    """This thread under SCHED_FIFO, where allowed (root, CAP_SYS_NICE), for the block: the
    writer stands for the adapter's hardware, which others' load on the host never delays.
    It sleeps between writes, so it never holds a core for long. Yields whether it is."""
    old_slack = _timer_slack(1)
    try:
        policy, param = os.sched_getscheduler(0), os.sched_getparam(0)
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(WRITER_PRIORITY))
    except (OSError, AttributeError):
        try:
            yield False
        finally:
            _timer_slack(old_slack)
        return
    try:
        yield True
    finally:
        os.sched_setscheduler(0, policy, param)
        _timer_slack(old_slack)


@dataclass
class _Delivery:
    """What one stretch of one mode measured, raw: stretches of a mode add up to its step."""

    sent: int
    delivered: int
    writes: int
    cpu_ns: int
    wall_ns: int
    switches: int
    loop_wakeups: int | None
    latencies: list[float]  # ms, from the write of each delivered frame's last byte
    line: list[float]  # ms, from its last byte on the line
    holds: list[float]  # ms, the adapter's hold of each frame's last byte
    errors: list[int]  # ns, how late each os.write was called
    writer_realtime: bool


def _deliver(
    bench: DaemonBench,
    mode: str,
    rate: float,
    seconds: float,
    baud: int,
    max_latency_ms: float,
    lateness_ms: float = 0.0,
) -> _Delivery:
    """``seconds`` of frames at ``rate`` Hz into ``bench``'s pty as ``mode`` delivers them,
    each write up to ``lateness_ms`` late."""
    first, frames = bench.fresh_frames(rate, seconds)
    count = len(frames)
    data = memoryview(b"".join(frames))
    plan = late(schedule(mode, count, rate, baud), lateness_ms, seed=first)
    line_end_ns = [k * 1e9 / rate + FRAME_LENGTH * BITS_PER_BYTE * 1e9 / baud for k in range(count)]
    written_wall = [0] * count
    written_mono = [0] * count
    errors: list[int] = []
    received: list[tuple[bytes, int]] = []
    master = bench.pty.master
    pid = bench.proc.pid

    # Two scrapes in a row: the second less the first is what a scrape wakes the daemon for
    # (accept, read, write), taken off the stretch's count with the scrape after it.
    first_scrape = bench.loop_wakeups()
    loop_before = bench.loop_wakeups()
    with _realtime() as writer_realtime:
        switches_before = voluntary_switches(pid)
        cpu_before = cpu_ns(pid)
        start_mono = time.monotonic_ns() + 2_000_000  # a little lead for the first write
        wall_offset = time.time_ns() - time.monotonic_ns()
        pos = 0
        k = 0  # the next frame to complete
        for at, end in plan:
            target = start_mono + round(at)
            while (left := target - time.monotonic_ns()) > SPIN_NS:
                # Between writes: the datagrams waiting (their stamps are the kernel's).
                received.extend(bench.gcs.receive())
                left = target - time.monotonic_ns()
                if left > SPIN_NS:
                    time.sleep((left - SPIN_NS) / 1e9)
            while time.monotonic_ns() < target:
                pass
            retry = False
            while pos < end:
                mono = time.monotonic_ns()
                wall = time.time_ns()
                if not retry:
                    errors.append(mono - target)
                retry = True
                try:
                    n = os.write(master, data[pos:end])
                except BlockingIOError:  # the pty is full: the daemon is behind
                    n = 0
                    time.sleep(0.0002)
                pos += n
                while k < count and (k + 1) * FRAME_LENGTH <= pos:
                    written_wall[k], written_mono[k] = wall, mono
                    k += 1
        arrived = _attitudes(received, first, count, {})
        deadline = time.monotonic() + DRAIN_TIMEOUT + max_latency_ms / 1000
        while len(arrived) < count and time.monotonic() < deadline:
            bench.poller.poll(20)
            _attitudes(list(bench.gcs.receive()), first, count, arrived)
    wall_ns = time.monotonic_ns() - start_mono
    switches = voluntary_switches(pid) - switches_before
    cpu = cpu_ns(pid) - cpu_before
    loop_after = bench.loop_wakeups()
    loop_wakeups = None
    if first_scrape is not None and loop_before is not None and loop_after is not None:
        loop_wakeups = loop_after - loop_before - (loop_before - first_scrape)
    return _Delivery(
        sent=count,
        delivered=len(arrived),
        writes=len(errors),
        cpu_ns=cpu,
        wall_ns=wall_ns,
        switches=switches,
        loop_wakeups=loop_wakeups,
        latencies=[(t - written_wall[i]) / 1e6 for i, t in arrived.items()],
        line=[(t - (start_mono + wall_offset + line_end_ns[i])) / 1e6 for i, t in arrived.items()],
        holds=[(written_mono[i] - start_mono - line_end_ns[i]) / 1e6 for i in range(count)],
        errors=errors,
        writer_realtime=writer_realtime,
    )


def summary(
    mode: str,
    rate: float,
    baud: int,
    max_latency_ms: float,
    runs: list[_Delivery],
    lateness_ms: float = 0.0,
) -> AdapterStep:
    """One mode's step from its stretches: their sums, and percentiles of all their frames."""
    sent = sum(r.sent for r in runs)
    delivered = sum(r.delivered for r in runs)
    cpu = sum(r.cpu_ns for r in runs)
    latencies = sorted(x for r in runs for x in r.latencies)
    line = sorted(x for r in runs for x in r.line)
    errors = sorted(x for r in runs for x in r.errors)
    return AdapterStep(
        mode=mode,
        max_latency_ms=max_latency_ms,
        lateness_ms=lateness_ms,
        rate_hz=rate,
        baud=baud,
        sent=sent,
        delivered=delivered,
        lost=sent - delivered,
        writes_per_frame=sum(r.writes for r in runs) / sent,
        wakeups_per_frame=sum(r.switches for r in runs) / sent,
        loop_wakeups_per_frame=(
            None
            if any(r.loop_wakeups is None for r in runs)
            else sum(r.loop_wakeups or 0 for r in runs) / sent
        ),
        cpu_us_per_frame=cpu / 1e3 / sent,
        cpu_share=cpu / sum(r.wall_ns for r in runs),
        latency_ms_p50=_percentile(latencies, 0.50),
        latency_ms_p99=_percentile(latencies, 0.99),
        latency_ms_max=latencies[-1] if latencies else float("nan"),
        line_latency_ms_p50=_percentile(line, 0.50),
        line_latency_ms_p99=_percentile(line, 0.99),
        line_latency_ms_max=line[-1] if line else float("nan"),
        hold_ms_max=max(x for r in runs for x in r.holds),
        writer_error_us_p50=_percentile(errors, 0.50) / 1e3,
        writer_error_us_p99=_percentile(errors, 0.99) / 1e3,
        writer_error_us_max=errors[-1] / 1e3,
        writer_late=sum(e >= LATE_NS for e in errors),
        writer_realtime=all(r.writer_realtime for r in runs),
    )


def _attitudes(
    received: list[tuple[bytes, int]], first: int, count: int, arrived: dict[int, int]
) -> dict[int, int]:
    """Adds to ``arrived`` (frame index in the step -> the kernel's receive time of its first
    ATTITUDE) those of ``received``; returns it."""
    for data, stamp in received:
        for msgid, offset, length in packets(data):
            if msgid == MSG_ATTITUDE:
                k = int(attitude_k(data, offset, length)) - first
                if 0 <= k < count and k not in arrived:
                    arrived[k] = stamp
    return arrived


# -- the runs -----------------------------------------------------------------------------------


@dataclass
class AdapterResult:
    rate_hz: float
    seconds: float
    baud: int
    modes: list[str]
    max_latency_ms: float  # of the second daemon's runs (0: none)
    rounds: int  # every daemon and mode in turn, this many times, each for seconds / rounds
    lateness_ms: list[float] = field(default_factory=lambda: [0.0])  # each taken in turn
    steps: list[AdapterStep] = field(default_factory=list)
    max_latency_note: str = ""  # why the max_latency runs are missing, when they are
    daemon_code: str = ""  # the tree whose daemon ran, and its commit

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


def _code(daemon_path: Path | None) -> str:
    """The other tree whose daemon runs, and its commit; "" for this one (the machine's
    commit says which)."""
    if daemon_path is None:
        return ""
    where = daemon_path
    try:
        git = ["git", "-C", str(where)]
        commit = subprocess.run(
            [*git, "rev-parse", "--short", "HEAD"], capture_output=True, text=True, timeout=5
        ).stdout.strip()
        dirty = subprocess.run(
            [*git, "status", "--porcelain", "--untracked-files=no", "navbridge"],
            capture_output=True,
            text=True,
            timeout=5,
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return str(where)
    return f"{where} at {commit}{' with changes not committed' if dirty else ''}"


def _last_log_line(path: Path) -> str:
    with contextlib.suppress(OSError):
        lines = path.read_text(errors="replace").strip().splitlines()
        if lines:
            return lines[-1].strip()
    return ""


def run(
    workdir: Path,
    rate: float,
    seconds: float,
    modes: list[str],
    baud: int = DEFAULT_BAUD,
    warmup_seconds: float = 1.0,
    max_latency_ms: float = MAX_LATENCY_MS,
    daemon_path: Path | None = None,
    rounds: int = ROUNDS,
    settle: float = SETTLE_SECONDS,
    lateness_ms: tuple[float, ...] = (0.0,),
) -> AdapterResult:
    """Each of ``modes`` for ``seconds`` at ``rate`` Hz in a daemon whose port is set to
    ``baud`` and, when ``max_latency_ms``, the same in a second daemon with ``[serial]
    max_latency`` set, skipped with a note if that daemon rejects the key. Both daemons run side
    by side, and ``rounds`` stretches take every daemon and mode in turn (the host's load, which
    drifts over seconds, then weighs on each alike), each after ``settle`` seconds of its mode not
    measured (the reader adapts to how its port delivers). A daemon that is not being sent
    frames sleeps: only its heartbeats wake it. Each of ``lateness_ms`` is taken in turn too:
    every write up to that much late (schedules.late)."""
    result = AdapterResult(rate, seconds, baud, list(modes), max_latency_ms, rounds)
    result.lateness_ms = list(lateness_ms)
    result.daemon_code = _code(daemon_path)
    benches: dict[float, DaemonBench] = {}
    try:
        for held in [0.0] + ([max_latency_ms] if max_latency_ms else []):
            where = workdir / f"max_latency_{held:g}"
            where.mkdir(parents=True, exist_ok=True)
            extra = f"max_latency = {held:g}\n" if held else ""
            benches[held] = DaemonBench(
                where,
                where / "daemon.log",
                baud=baud,
                serial_extra=extra,
                daemon_path=daemon_path,
                metrics=True,
            )
        for held, bench in list(benches.items()):
            try:
                bench.wait_heartbeat()
            except RuntimeError:
                if not (held and bench.proc.poll() == EX_CONFIG):
                    raise
                line = _last_log_line(bench.log_path).replace(str(bench.config), "bench.toml")
                result.max_latency_note = (
                    f"not run: the daemon under test rejects `[serial] max_latency` "
                    f"(exit {EX_CONFIG}: {line})"
                )
                del benches[held]
                bench.close()
        for bench in benches.values():
            bench.warm_up(rate, warmup_seconds)
        runs: dict[tuple[float, float, str], list[_Delivery]] = {
            (held, lateness, mode): []
            for held in benches
            for lateness in lateness_ms
            for mode in modes
        }
        for _ in range(rounds):
            for (held, lateness, mode), stretches in runs.items():
                bench = benches[held]
                bench.pause(0.3)
                _deliver(bench, mode, rate, settle, baud, held, lateness)  # not measured
                stretches.append(
                    _deliver(bench, mode, rate, seconds / rounds, baud, held, lateness)
                )
        result.steps = [
            summary(m, rate, baud, h, stretches, lateness)
            for (h, lateness, m), stretches in runs.items()
        ]
    finally:
        statuses = {held: bench.close() for held, bench in benches.items()}
    for held, status in statuses.items():
        if status != 0:
            raise RuntimeError(f"the daemon exited with {status}; see {benches[held].log_path}")
    return result


# -- the figures and the table -------------------------------------------------------------------


def figures(result: dict[str, Any]) -> dict[str, Any]:
    """Per mode: wake-ups per frame (the loop's, and the kernel's context switches), CPU share
    and its ratio to ``whole``'s of the same daemon, p99 latency and frames lost;
    ``max_latency_<mode>_*`` for the second daemon's runs, whose ratio is to the same mode
    without max_latency; ``late_`` before either for the writes made late, whose ratios are
    to the late runs'."""
    plain = _plain(result)
    out: dict[str, Any] = {}
    for s in result["steps"]:
        prefix = f"max_latency_{s['mode']}" if s["max_latency_ms"] else s["mode"]
        prefix = f"late_{prefix}" if s.get("lateness_ms") else prefix
        versus = plain.get((s.get("lateness_ms", 0), s["mode"] if s["max_latency_ms"] else "whole"))
        out[f"{prefix}_wakeups_per_frame"] = s["wakeups_per_frame"]
        out[f"{prefix}_loop_wakeups_per_frame"] = s.get("loop_wakeups_per_frame")
        out[f"{prefix}_cpu_share"] = s["cpu_share"]
        out[f"{prefix}_cpu_ratio"] = (
            s["cpu_share"] / versus["cpu_share"] if versus and versus["cpu_share"] else None
        )
        out[f"{prefix}_latency_ms_p99"] = s["latency_ms_p99"]
        out[f"{prefix}_lost"] = s["lost"]
    return out


def _plain(result: dict[str, Any]) -> dict[tuple[float, str], dict[str, Any]]:
    """The steps without max_latency, by (lateness, mode)."""
    return {
        (s.get("lateness_ms", 0), s["mode"]): s for s in result["steps"] if not s["max_latency_ms"]
    }


def table(result: dict[str, Any]) -> list[str]:
    """The adapter modes as Markdown lines: one row per mode, lateness and daemon; a ratio is to
    ``whole`` of the same lateness."""
    plain = _plain(result)
    latest = max(result.get("lateness_ms", [0.0]))
    lateness = f"; then each write up to {latest:g} ms late, at random" if latest else ""
    turns = " and the daemons without and with max_latency" if result["max_latency_ms"] else ""
    lines = [
        f"Frames delivered as USB serial adapters do, {result['rate_hz']:g} Hz at "
        f"{result['baud']} baud, {result['seconds']:g} s each in {result['rounds']} rounds "
        f"that take the modes{turns} in turn "
        "(docs/performance.md): `whole` a frame per write; `cp210x` "
        f"{CP210X_CHUNKS} chunks a frame at the line's timing; `ftdi16`, `ftdi1` 62-byte "
        f"packets and the latency timer at 16 or 1 ms{lateness}. Latency from the write of "
        "the frame's last byte (the adapter's hold is in \"from the line\").",
        "",
        "| delivery | max_latency | late | writes/frame | wake-ups/frame | context switches/frame "
        "| CPU share | ÷ whole | latency p50 / p99 / max | from the line, p99 | lost | "
        "writer's error p99 / max |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for s in result["steps"]:
        late_ms = s.get("lateness_ms", 0)
        whole = plain.get((late_ms, "whole"))
        ratio = s["cpu_share"] / whole["cpu_share"] if whole and whole["cpu_share"] else None
        same = plain.get((late_ms, s["mode"]))
        if s["max_latency_ms"] and same and same["cpu_share"] and s["mode"] != "whole":
            ratio_text = f"{_n(ratio, 2)} ({_n(s['cpu_share'] / same['cpu_share'], 2)} of its own)"
        else:
            ratio_text = _n(ratio, 2)
        lines.append(
            f"| `{s['mode']}` | {_n(s['max_latency_ms'], 0) + ' ms' if s['max_latency_ms'] else ''}"
            f" | {f'≤ {late_ms:g} ms' if late_ms else ''} | {_n(s['writes_per_frame'], 2)} | "
            f"{_n(s.get('loop_wakeups_per_frame'), 2)} | {_n(s['wakeups_per_frame'], 2)} | "
            f"{_n(s['cpu_share'] * 100, 2)} % | {ratio_text} | {_n(s['latency_ms_p50'], 3)} / "
            f"{_n(s['latency_ms_p99'], 3)} / {_n(s['latency_ms_max'], 3)} ms | "
            f"{_n(s['line_latency_ms_p99'], 3)} ms | {s['lost']} | "
            f"{_n(s['writer_error_us_p99'])} / {_n(s['writer_error_us_max'])} µs |"
        )
    if result["max_latency_note"]:
        held = f"`max_latency = {result['max_latency_ms']:g}`"
        lines += ["", f"{held}: {result['max_latency_note']}."]
    if result["daemon_code"]:
        lines += ["", f"The daemon's code: {result['daemon_code']}."]
    return lines


# -- python -m navbridge.bench.adapters ----------------------------------------------------------


def parse_modes(text: str) -> list[str]:
    modes = [m.strip() for m in text.split(",") if m.strip()]
    unknown = [m for m in modes if m not in MODES]
    if unknown:
        raise argparse.ArgumentTypeError(
            f"unknown delivery mode {', '.join(unknown)} (choose from {', '.join(MODES)})"
        )
    return modes


def parse_lateness(text: str) -> list[float]:
    try:
        values = [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        values = []
    if not values or not all(0 <= v <= 100 for v in values):
        raise argparse.ArgumentTypeError(
            f"{text!r}: milliseconds from 0 to 100, by comma (0,1: on time and up to 1 ms late)"
        )
    return values


def main(argv: list[str] | None = None) -> int:
    import tempfile

    p = argparse.ArgumentParser(
        prog="python -m navbridge.bench.adapters",
        description="The daemon with frames delivered as USB serial adapters do, alone.",
    )
    p.add_argument("--out", type=Path, default=None, help="write adapters.{md,json} here")
    p.add_argument("--adapters", type=parse_modes, default=list(MODES), help="modes, by comma")
    p.add_argument("--baud", type=int, default=DEFAULT_BAUD, help="the line's baud")
    p.add_argument("--rate", type=float, default=200.0, help="the device's rate (Hz)")
    p.add_argument("--seconds", type=float, default=10.0, help="for each mode")
    p.add_argument("--max-latency", type=float, default=MAX_LATENCY_MS, help="ms; 0: not run")
    p.add_argument(
        "--daemon-path", type=Path, default=None, help="the daemon's PYTHONPATH (another tree)"
    )
    p.add_argument(
        "--lateness",
        type=parse_lateness,
        default=[0.0],
        help="ms, by comma: each write up to this much late, at random; each taken in turn",
    )
    p.add_argument("--quick", action="store_true", help="short steps: checks, not figures")
    args = p.parse_args(argv)
    if (problem := line_problem(args.rate, args.baud)) is not None:
        p.error(f"--baud {args.baud} with --rate {args.rate:g}: {problem}")
    quick = (0.5, 0.2, QUICK_ROUNDS, QUICK_SETTLE_SECONDS)
    seconds, warmup, rounds, settle = (
        quick if args.quick else (args.seconds, 1.0, ROUNDS, SETTLE_SECONDS)
    )
    with tempfile.TemporaryDirectory(prefix="navbridge-adapters-") as tmp:
        result = run(
            Path(tmp),
            args.rate,
            seconds,
            args.adapters,
            args.baud,
            warmup,
            args.max_latency,
            args.daemon_path,
            rounds,
            settle,
            tuple(args.lateness),
        ).as_dict()
    text = "\n".join(table(result)) + "\n"
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        (args.out / "adapters.json").write_text(json.dumps(result, indent=2) + "\n")
        (args.out / "adapters.md").write_text(text)
    sys.stdout.write(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
