"""The cost of a frame against other trees of navbridge, in one session:
``python -m navbridge.bench.versus TREE [TREE ...]`` (docs/performance.md).

Each round runs, for this tree and each TREE in turn (the order reversed every other round, so that
no tree always follows another), the in-process loop (``core.bridging``: decode, translate, pack) in
a process of its own with that tree's navbridge, then, unless ``--no-daemon``, the whole daemon for
``--seconds`` at 200 Hz (``daemon.DaemonBench``), each followed by the asyncio relay
(``floor.measure``). For this tree each round also measures two floors: its work alone in process
(``core.work_alone``: the decoder, the translator and the packer back to back, nothing between them)
and, unless ``--no-daemon``, its in-process path (``core.paced_bridge``: ``Bridge.on_serial_data``,
what ``bridging`` times) paced at 200 Hz as the daemon is woken, beside the pacing with no work
(``core.paced_sleep``): their difference is what a frame's work costs with cold caches, which the
daemon pays on top of what the relay pays. It prints every round and then the medians, with each
tree's in-process median over the first tree's and each daemon's over the relay's. On a shared host
single rounds swing by a third: the medians are the figures.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

import navbridge
from navbridge.bench.children import die_with_parent

RATE = 200.0
HERE = Path(navbridge.__file__).resolve().parent.parent

# Run with the tree's navbridge first on the path (and as the working directory, which ``-c``
# puts first). Older trees keep the Bridge in navbridge/app.py; bench/core.py imports it.
_IN_PROCESS = (
    "import sys\n"
    "from navbridge.bench.core import bridging\n"
    "from navbridge.bench.stream import FrameStream\n"
    "print(bridging(FrameStream(200.0), int(sys.argv[1]), int(sys.argv[2])))\n"
)


_WORK_ALONE = _IN_PROCESS.replace("bridging", "work_alone")


def in_process(tree: Path, frames: int, repeat: int, program: str = _IN_PROCESS) -> float:
    """µs per frame of ``tree``'s ``bench.core.bridging`` (or ``program``'s figure), in a
    process of its own."""
    env = {**os.environ, "PYTHONPATH": str(tree)}
    done = subprocess.run(
        [sys.executable, "-c", program, str(frames), str(repeat)],
        cwd=tree,
        env=env,
        capture_output=True,
        text=True,
        check=False,
    )
    if done.returncode != 0:
        raise RuntimeError(f"{tree}: the in-process loop failed: {done.stderr.strip()[-500:]}")
    return float(done.stdout.split()[-1])


def whole_daemon(tree: Path, seconds: float) -> float:
    """µs of CPU per frame of ``tree``'s daemon at 200 Hz on a pty and UDP."""
    from navbridge.bench.daemon import DaemonBench

    with tempfile.TemporaryDirectory(prefix="navbridge-versus-") as tmp:
        bench = DaemonBench(Path(tmp), Path(tmp) / "daemon.log", daemon_path=tree)
        try:
            bench.wait_heartbeat()
            bench.warm_up(RATE, 1.0)
            step = bench.step(RATE, seconds)
        finally:
            bench.close()
    return step.cpu_us_per_frame


def paced_floors(seconds: float) -> tuple[float, float]:
    """This tree's in-process path paced at 200 Hz and the pacing alone, at the same time,
    each in a process of its own (``bench/baseline.py``): µs of CPU per frame each."""
    frames = str(round(RATE * seconds))
    procs = [
        subprocess.Popen(
            [sys.executable, "-m", "navbridge.bench.baseline", kind, str(RATE), frames],
            stdout=subprocess.PIPE,
            text=True,
            preexec_fn=die_with_parent,
        )
        for kind in ("bridge", "sleep")
    ]
    figures = []
    try:
        for proc in procs:
            out, _ = proc.communicate(timeout=seconds + 60.0)
            if proc.returncode != 0:
                raise RuntimeError("a paced loop failed")
            figures.append(json.loads(out.splitlines()[-1])["paced_us"])
    finally:
        for proc in procs:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
    return figures[0], figures[1]


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="python -m navbridge.bench.versus", description=__doc__)
    p.add_argument("trees", nargs="*", type=Path, help="other trees (git worktrees) of navbridge")
    p.add_argument("--rounds", type=int, default=8)
    p.add_argument("--frames", type=int, default=20000, help="for the in-process loop")
    p.add_argument("--repeat", type=int, default=5, help="the in-process loop: the best of N")
    p.add_argument("--seconds", type=float, default=10.0, help="the daemon's and the relay's")
    p.add_argument("--no-daemon", action="store_true", help="the in-process loop only")
    return p.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    trees = [HERE, *(t.resolve() for t in args.trees)]
    for tree in trees:
        if not (tree / "navbridge" / "bench" / "core.py").is_file():
            print(f"{tree}: not a tree of navbridge (no navbridge/bench/core.py)", file=sys.stderr)
            return 2
    inproc: dict[Path, list[float]] = {t: [] for t in trees}
    daemon: dict[Path, list[float]] = {t: [] for t in trees}
    relay: list[float] = []
    alone: list[float] = []  # this tree's work alone, in process
    paced: list[tuple[float, float]] = []  # this tree's path paced, the pacing alone
    from navbridge.bench import floor

    for k in range(args.rounds):
        for tree in trees if k % 2 == 0 else trees[::-1]:
            inproc[tree].append(in_process(tree, args.frames, args.repeat))
            line = f"round {k + 1}: {tree}: in process {inproc[tree][-1]:.2f} µs"
            if not args.no_daemon:
                daemon[tree].append(whole_daemon(tree, args.seconds))
                relay.append(floor.measure(RATE, args.seconds).cpu_us_per_frame)
                line += f", daemon {daemon[tree][-1]:.1f} µs, relay {relay[-1]:.1f} µs"
            print(line, flush=True)
            if tree == HERE:
                alone.append(in_process(tree, args.frames, args.repeat, _WORK_ALONE))
                line = f"round {k + 1}: {tree}: its work alone {alone[-1]:.2f} µs"
                if not args.no_daemon:
                    paced.append(paced_floors(args.seconds))
                    line += f", paced {paced[-1][0]:.1f} µs, the pacing alone {paced[-1][1]:.1f} µs"
                print(line, flush=True)
    first = statistics.median(inproc[trees[0]])
    print(f"\nmedians of {args.rounds} rounds (first: this tree, {HERE})")
    for tree in trees:
        median = statistics.median(inproc[tree])
        line = f"{tree}: in process {median:.2f} µs ({median / first:.2f} of the first)"
        if relay:
            d = statistics.median(daemon[tree])
            line += f"; daemon {d:.1f} µs ({d / statistics.median(relay):.2f} of the relay)"
        print(line)
    floor_in = statistics.median(alone)
    print(
        f"this tree's work alone, in process: {floor_in:.2f} µs "
        f"({floor_in / first:.2f} of its whole path)"
    )
    if relay:
        r = statistics.median(relay)
        print(f"the asyncio relay: {r:.1f} µs")
        work = statistics.median(p - s for p, s in paced)
        print(
            f"this tree's in-process path paced at {RATE:g} Hz: "
            f"{statistics.median(p for p, _ in paced):.1f} µs, the pacing alone "
            f"{statistics.median(s for _, s in paced):.1f} µs: the work's own {work:.1f} µs a "
            f"frame, {work / r:.2f} of the relay"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
