"""``navbridge monitor [--connect ENDPOINT]``: a live terminal view of a running daemon
(clients/monitor.py)."""

from __future__ import annotations

import argparse

from navbridge.cli.common import Command
from navbridge.clients import monitor
from navbridge.clients.monitor import DEFAULT_CONNECT
from navbridge.exits import EX_UNAVAILABLE

DESCRIPTION = f"""\
A live terminal view of a running navbridge daemon over MAVLink: attitude, position, fix, sensor
health and decoder errors, message rates, compass calibration, STATUSTEXTs. Ctrl-C quits.

The default --connect {DEFAULT_CONNECT} listens like a ground station, where
`navbridge run --out udp:127.0.0.1:14550` sends (stop QGroundControl first, or give the daemon a
second --out). For a daemon endpoint udpin:HOST:PORT use --connect udpout:HOST:PORT."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--connect",
        default=DEFAULT_CONNECT,
        metavar="ENDPOINT",
        help=f"pymavlink network endpoint to reach the daemon (default {DEFAULT_CONNECT})",
    )
    parser.add_argument("--system", type=int, metavar="N", help="the daemon's system id")
    parser.add_argument("--component", type=int, metavar="N", help="the daemon's component id")
    parser.add_argument(
        "--duration",
        type=float,
        metavar="S",
        help=f"quit after S seconds (exit {EX_UNAVAILABLE} if no daemon was heard)",
    )


def run(args: argparse.Namespace) -> int:
    options = monitor.MonitorOptions(args.connect, args.system, args.component, args.duration)
    return monitor.run(options)


COMMAND = Command(
    name="monitor",
    help="live terminal view of a running daemon",
    description=DESCRIPTION,
    add_arguments=add_arguments,
    run=run,
)
