"""The floor: what any bridge pays at a rate before it does any work.

``python -m navbridge.bench.floor relay PTY PORT`` is the least a serial-to-UDP bridge in
Python can do: an asyncio loop that wakes when the pty is readable, reads what is there and
sends one datagram of the same size to ``127.0.0.1:PORT``. Nothing is decoded, translated or
packed. ``relay.c`` is the same relay in C (epoll, read, sendto), built with the machine's C
compiler when it has one: what the machine itself charges for a wake-up, a read and a send,
with no interpreter at all.

``measure`` streams the benchmark's frames into a relay at a rate and reads its CPU time the
way the daemon's is read. The daemon minus the asyncio floor is what navbridge itself costs;
the C floor is the least any program, in any language, pays here at that rate (a virtual
machine's wake-ups are dear: the caches are cold each time).
"""

from __future__ import annotations

import asyncio
import os
import shlex
import shutil
import socket
import subprocess
import sys
import tempfile
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from navbridge.bench.children import die_with_parent
from navbridge.bench.daemon import GroundStation, Pty, cpu_ns
from navbridge.bench.stream import FrameStream

STARTUP_TIMEOUT = 10.0
RELAY_C = Path(__file__).with_name("relay.c")


@dataclass
class FloorResult:
    rate_hz: float
    frames: int
    delivered: int  # datagrams that reached the ground station
    cpu_us_per_frame: float
    cpu_share: float

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


async def _relay(path: str, port: int) -> None:
    fd = os.open(path, os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.setblocking(False)
    target = ("127.0.0.1", port)
    loop = asyncio.get_running_loop()

    def readable() -> None:
        try:
            data = os.read(fd, 4096)
        except BlockingIOError:
            return
        sock.sendto(data, target)

    loop.add_reader(fd, readable)
    sock.sendto(b"ready", target)
    await asyncio.Event().wait()  # until terminated


def python_relay() -> list[str]:
    """The command of the asyncio relay (PTY and PORT are appended)."""
    return [sys.executable, "-m", "navbridge.bench.floor", "relay"]


def build_c_relay(directory: Path) -> list[str] | None:
    """``relay.c`` compiled into ``directory``: its command, or None without a C compiler (or
    when it does not build: the C floor is then not measured)."""
    cc = shlex.split(os.environ.get("CC", "")) or [shutil.which("cc") or shutil.which("gcc") or ""]
    if not cc[0]:
        return None
    binary = directory / "relay"
    try:
        subprocess.run(
            [*cc, "-O2", "-o", str(binary), str(RELAY_C)],
            check=True,
            capture_output=True,
            timeout=60,
        )
    except (OSError, subprocess.SubprocessError):
        return None
    return [str(binary)]


def measure(rate: float, seconds: float, relay: list[str] | None = None) -> FloorResult:
    """A relay (``relay``'s command; the asyncio one by default) fed ``rate`` frames a second
    for ``seconds``: its CPU per frame."""
    pty = Pty()
    gcs = GroundStation()
    proc = subprocess.Popen(
        [*(relay or python_relay()), pty.path, str(gcs.port)], preexec_fn=die_with_parent
    )
    try:
        deadline = time.monotonic() + STARTUP_TIMEOUT
        while not any(data == b"ready" for data, _ in gcs.receive()):
            if time.monotonic() > deadline or proc.poll() is not None:
                raise RuntimeError("the floor relay did not start")
            time.sleep(0.01)
        stream = FrameStream(rate)
        count = max(1, round(rate * seconds))
        frames = stream.frames(0, count)
        # A second of warm-up at the rate, as the daemon gets.
        warm = stream.frame(0)
        period = 1.0 / rate
        due = time.monotonic()
        for _ in range(round(rate)):
            os.write(pty.master, warm)
            due += period
            time.sleep(max(0.0, due - time.monotonic()))
        for _ in gcs.receive():
            pass  # the warm-up's datagrams
        delivered = 0
        before, t0 = cpu_ns(proc.pid), time.monotonic_ns()
        due = time.monotonic()
        for frame in frames:
            os.write(pty.master, frame)
            due += period
            pause = due - time.monotonic()
            if pause > 0:
                time.sleep(pause)
            delivered += sum(1 for _ in gcs.receive())
        time.sleep(0.05)
        cpu = cpu_ns(proc.pid) - before
        wall = time.monotonic_ns() - t0
        delivered += sum(1 for _ in gcs.receive())
    finally:
        proc.terminate()
        proc.wait(5)
        gcs.close()
        pty.close()
    return FloorResult(rate, count, delivered, cpu / 1e3 / count, cpu / wall)


def main(argv: list[str]) -> int:
    if len(argv) == 3 and argv[0] == "relay":
        asyncio.run(_relay(argv[1], int(argv[2])))  # until SIGTERM
        return 0
    rate = float(argv[0]) if argv else 200.0
    seconds = float(argv[1]) if len(argv) > 1 else 10.0
    print("asyncio:", measure(rate, seconds))
    with tempfile.TemporaryDirectory() as tmp:
        c_relay = build_c_relay(Path(tmp))
        print("C:", measure(rate, seconds, c_relay) if c_relay else "relay.c did not build")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
