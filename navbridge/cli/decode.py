"""``navbridge decode FILE... [--format csv|jsonl] [-o OUT]``: a capture or raw dump as rows
(offline/decode.py says what the rows hold)."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from navbridge.cli.common import Command
from navbridge.exits import EX_CANTCREAT
from navbridge.offline.decode import FORMATS
from navbridge.offline.extras import require
from navbridge.offline.inputs import ToolError, no_frames, read_capture

DESCRIPTION = """\
Decode a capture (navbridge record / run --record) or a raw byte dump of the serial line into
one row per frame: CSV of the navigation frames (columns: the declared field names, SI units)
or JSONL of every frame. Throughput and the decoder's drop counters go to stderr."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("files", nargs="+", type=Path, metavar="FILE", help="capture or raw dump")
    parser.add_argument(
        "--format", choices=FORMATS, help="csv or jsonl (default: from OUT's suffix, else csv)"
    )
    parser.add_argument("-o", "--output", type=Path, metavar="OUT", help="default: stdout")


def run(args: argparse.Namespace) -> int:
    require("numpy")
    from navbridge.offline.decode import summary, timed_chunks, write
    from navbridge.offline.framearray import locate

    fmt = args.format
    if fmt is None:
        fmt = "jsonl" if args.output and args.output.suffix in (".jsonl", ".json") else "csv"
    started = time.perf_counter()
    captures = [read_capture(path) for path in args.files]
    size = sum(c.data_bytes for c in captures)
    located = locate(timed_chunks(captures))
    if located.stats.frames_decoded == 0:  # before OUT is opened: no empty file left behind
        raise no_frames(", ".join(map(str, args.files)), size, "decode")
    if args.output is None:
        try:
            write(located, fmt, sys.stdout)
            sys.stdout.flush()
        except BrokenPipeError:  # `navbridge decode FILE | head`: the reader has had enough
            sys.stdout = None  # type: ignore[assignment]  (no second error at exit)
            return 0
    else:
        try:
            out = open(args.output, "w", newline="")  # noqa: SIM115
        except OSError as exc:
            raise ToolError(f"{args.output}: {exc.strerror or exc}", EX_CANTCREAT) from None
        with out:
            write(located, fmt, out)
    seconds = time.perf_counter() - started
    for line in summary(located, captures, size, seconds):
        print(f"navbridge decode: {line}", file=sys.stderr)
    return 0


COMMAND = Command(
    name="decode",
    help="decode a capture or raw dump to CSV or JSONL",
    description=DESCRIPTION,
    add_arguments=add_arguments,
    run=run,
)
