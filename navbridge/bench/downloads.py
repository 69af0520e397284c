"""``python -m navbridge.bench.downloads``: the web console's CSV downloads against the stream.

The daemon at 200 Hz with ``--web`` on a real pty and UDP (daemon.py's DaemonBench), a capture
of 8 MB (about 1.7 h at 10 Hz) in its recordings directory, and the CSV of it asked for twice
at once by a client in a process of its own, while the frames stream. Printed: the longest gap
between ATTITUDE messages at the ground station (kernel receive stamps), the daemon's RSS growth
(its VmHWM at the end against its VmRSS before), the CSV worker's peak RSS, what each download
got, and the daemon's own loop lag (the web state's ``bridge.loop``).
"""

from __future__ import annotations

import argparse
import asyncio
import json
import subprocess
import sys
import tempfile
import time
import urllib.request
from pathlib import Path
from typing import Any

import aiohttp

from navbridge.bench.children import die_with_parent
from navbridge.bench.daemon import DaemonBench, free_port, memory_mb
from navbridge.bench.pages import tell, wait_listening
from navbridge.bench.stream import write_capture

CAPTURE_MB = 8.0
RATE = 200.0
DOWNLOADS = 2
SAMPLE = 0.05  # s between looks at the worker's memory


def run(
    workdir: Path,
    megabytes: float,
    rate: float,
    downloads: int,
    seconds: float,
    daemon_path: Path | None = None,
) -> dict:
    """The measurement; ``daemon_path``: another tree's navbridge as the daemon (its figures
    before a change: daemon.py's DaemonBench)."""
    workdir.mkdir(parents=True, exist_ok=True)
    recordings = workdir / "recordings"  # the default: <state_dir>/recordings
    recordings.mkdir()
    frames = write_capture(recordings / "flight.capture", megabytes)
    port = free_port()
    url = f"http://127.0.0.1:{port}"
    bench = DaemonBench(
        workdir, workdir / "daemon.log", ["--web", f"127.0.0.1:{port}"], daemon_path=daemon_path
    )
    child: subprocess.Popen[str] | None = None
    try:
        bench.wait_heartbeat()
        wait_listening(port, bench)
        bench.warm_up(rate, 1.0)
        _, rss_before = bench.memory()
        hwm_before, _ = bench.memory()
        child = subprocess.Popen(
            [sys.executable, "-m", "navbridge.bench.downloads", "--client", url, str(downloads),
             str(bench.proc.pid)],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            text=True,
            preexec_fn=die_with_parent,
        )  # fmt: skip
        assert child.stdout is not None
        if child.stdout.readline().strip() != "ready":
            raise RuntimeError("the download client did not start")
        tell(child, "start")
        step = bench.step(rate, seconds)
        got = json.loads(child.stdout.readline())
        hwm_after, rss_after = bench.memory()
        with urllib.request.urlopen(f"{url}/api/state", timeout=10) as response:
            loop = json.loads(response.read())["bridge"].get("loop")  # None: not measured
    finally:
        if child is not None:
            child.kill()
            child.wait()
        status = bench.close()
    if status != 0:
        raise RuntimeError(f"the daemon exited with {status}; see {workdir / 'daemon.log'}")
    return {
        "capture_mb": megabytes,
        "capture_frames": frames,
        "rate_hz": rate,
        "seconds": step.seconds,
        "attitude_sent": step.sent,
        "attitude_lost": step.lost,
        "attitude_gap_ms_max": step.gap_ms_max,
        "latency_ms_max": step.latency_ms_max,
        "rss_before_mb": rss_before,
        "hwm_before_mb": hwm_before,
        "hwm_after_mb": hwm_after,
        "rss_after_mb": rss_after,
        "rss_growth_mb": hwm_after - rss_before,
        "loop_lag_ms_max": None if loop is None else loop["lag_max"] * 1000,
        **got,
    }


# -- the client's process -------------------------------------------------------------------------


async def _download(session: aiohttp.ClientSession, url: str) -> dict[str, Any]:
    began = time.monotonic()
    async with session.get(url) as response:
        if response.status != 200:
            error = (await response.json()).get("error")
            return {"status": response.status, "error": error, "seconds": time.monotonic() - began}
        size = 0
        try:
            async for chunk in response.content.iter_chunked(64 * 1024):
                size += len(chunk)
        except aiohttp.ClientPayloadError as exc:  # cut short by the daemon
            return {"status": 200, "bytes": size, "error": str(exc)}
        return {"status": 200, "bytes": size, "seconds": time.monotonic() - began}


def _worker_peak_mb(daemon: int) -> float:
    """The largest VmHWM of the daemon's children now (the CSV worker), MB; 0 when none."""
    peak = 0.0
    try:
        with open(f"/proc/{daemon}/task/{daemon}/children") as f:
            children = [int(pid) for pid in f.read().split()]
    except OSError:
        return 0.0
    for pid in children:
        try:
            hwm, _ = memory_mb(pid)
        except (OSError, KeyError):  # it has just ended
            continue
        peak = max(peak, hwm)
    return peak


async def _client(url: str, count: int, daemon: int) -> None:
    loop = asyncio.get_running_loop()
    print("ready", flush=True)
    if (await loop.run_in_executor(None, sys.stdin.readline)).strip() != "start":
        raise RuntimeError("expected start")
    worker_peak = 0.0

    async def watch() -> None:
        nonlocal worker_peak
        while True:
            worker_peak = max(worker_peak, _worker_peak_mb(daemon))
            await asyncio.sleep(SAMPLE)

    watcher = asyncio.create_task(watch())
    timeout = aiohttp.ClientTimeout(total=None)
    async with aiohttp.ClientSession(timeout=timeout) as session:
        target = f"{url}/recordings/flight.capture.csv"
        results = await asyncio.gather(*(_download(session, target) for _ in range(count)))
    watcher.cancel()
    print(json.dumps({"downloads": results, "worker_peak_mb": worker_peak}), flush=True)


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    if args[:1] == ["--client"]:
        asyncio.run(_client(args[1], int(args[2]), int(args[3])))
        return 0
    p = argparse.ArgumentParser(prog="python -m navbridge.bench.downloads", description=__doc__)
    p.add_argument("--capture-mb", type=float, default=CAPTURE_MB)
    p.add_argument("--rate", type=float, default=RATE, help="the device's rate (Hz)")
    p.add_argument("--downloads", type=int, default=DOWNLOADS, help="CSVs asked for at once")
    p.add_argument("--seconds", type=float, default=30.0, help="frames streamed meanwhile")
    p.add_argument(
        "--daemon-path", type=Path, help="the tree whose navbridge is the daemon (default: this)"
    )
    a = p.parse_args(args)
    print(
        f"navbridge bench: {a.downloads} CSVs of a {a.capture_mb:g} MB capture asked for at "
        f"once, the device at {a.rate:g} Hz for {a.seconds:g} s ...",
        flush=True,
    )
    with tempfile.TemporaryDirectory(prefix="navbridge-bench-") as tmp:
        result = run(Path(tmp), a.capture_mb, a.rate, a.downloads, a.seconds, a.daemon_path)
    print(json.dumps(result, indent=2))
    print(summary(result))
    return 0


def summary(r: dict[str, Any]) -> str:
    lag = "not measured" if r["loop_lag_ms_max"] is None else f"{r['loop_lag_ms_max']:.1f} ms"
    answers = ", ".join(
        f"{d['status']} ({d['bytes'] / 1e6:.1f} MB in {d.get('seconds', float('nan')):.1f} s)"
        if d["status"] == 200 and "error" not in d
        else f"{d['status']} ({d['error']})"
        for d in r["downloads"]
    )
    return (
        f"downloads: {answers}\n"
        f"longest ATTITUDE gap at {r['rate_hz']:g} Hz: {r['attitude_gap_ms_max']:.1f} ms "
        f"({r['attitude_lost']} of {r['attitude_sent']} lost); "
        f"daemon RSS growth: {r['rss_growth_mb']:.1f} MB "
        f"({r['rss_before_mb']:.1f} MB before, {r['hwm_after_mb']:.1f} MB peak); "
        f"CSV worker peak: {r['worker_peak_mb']:.1f} MB; "
        f"loop lag since start: {lag}"
    )


if __name__ == "__main__":
    raise SystemExit(main())
