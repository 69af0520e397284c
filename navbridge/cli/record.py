"""``navbridge record --serial PORT -o FILE``: a NAV device's serial output into a capture, on a
port of its own (``navbridge run --record`` records what a running daemon reads)."""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import logging
import os
import signal
import sys
from pathlib import Path

from navbridge.capture.recorder import Recorder
from navbridge.cli.common import Command, add_rotation_argument
from navbridge.exits import EX_CANTCREAT

DESCRIPTION = """\
Record a NAV device's serial output into a capture file (timestamps kept, for replay and decode).
Runs until Ctrl-C or SIGTERM. The port must not be open in a running daemon: to record what a
daemon reads, use `navbridge run --record FILE` instead."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--serial", required=True, metavar="PORT_OR_URL", help="device or URL")
    parser.add_argument("--baud", type=int, default=115200, metavar="N", help="default 115200")
    parser.add_argument("-o", "--output", required=True, type=Path, metavar="FILE")
    add_rotation_argument(parser, "--max-size")
    parser.add_argument(
        "--duration", type=float, metavar="S", help="stop after S seconds (default: never)"
    )


async def record(
    port: str, baud: int, recorder: Recorder, duration: float | None, stop: asyncio.Event
) -> None:
    from navbridge.adapters.serial import SerialPort

    device = SerialPort(port, baud, on_data=recorder.write)
    task = asyncio.create_task(device.run())
    try:
        if duration is None:
            await stop.wait()
        else:
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(stop.wait(), duration)
    finally:
        task.cancel()
        with contextlib.suppress(asyncio.CancelledError):
            await task


def run(args: argparse.Namespace) -> int:
    logging.basicConfig(level=logging.INFO, format="%(message)s", stream=sys.stderr)
    try:
        recorder = Recorder(args.output, args.max_size, args.baud)
    except OSError as exc:
        print(f"navbridge record: {args.output}: {exc.strerror or exc}", file=sys.stderr)
        return EX_CANTCREAT

    async def record_until_stopped() -> None:
        stop = asyncio.Event()
        loop = asyncio.get_running_loop()
        for sig in (signal.SIGTERM, signal.SIGINT):
            loop.add_signal_handler(sig, stop.set)
        await record(args.serial, args.baud, recorder, args.duration, stop)

    try:
        asyncio.run(record_until_stopped())
    finally:
        recorder.close()
    files = ", ".join(os.fspath(p) for p in recorder.files)
    print(f"recorded {recorder.bytes_recorded} bytes to {files}", file=sys.stderr)
    return 0


COMMAND = Command(
    name="record",
    help="record a NAV device's serial output to a capture file",
    description=DESCRIPTION,
    add_arguments=add_arguments,
    run=run,
)
