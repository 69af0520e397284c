"""``navbridge magcal start|cancel|accept|status``: compass calibration of a running daemon.

The tool is a ground station: it speaks MAVLink to the daemon over the network and never opens
the serial port, which the daemon owns. By default it listens on ``udpin:127.0.0.1:14550``, where
``navbridge run --out udp:127.0.0.1:14550`` (the demo, and QGroundControl's port) sends; a daemon
with a ``udpin:HOST:PORT`` endpoint is reached with ``--connect udpout:HOST:PORT``.

This module is the command's interface (flags, help, exit statuses) and imports nothing heavy,
so that ``navbridge --help`` stays quick; the client is navbridge.clients.magcal.
"""

from __future__ import annotations

import argparse

from navbridge.cli.common import Command
from navbridge.clients.magcal_options import (
    ACTIONS,
    DEFAULT_CONNECT,
    DEFAULT_START_TIMEOUT,
    DEFAULT_STATUS_TIMEOUT,
    EXIT_CANCELLED,
    EXIT_CONFIG,
    EXIT_FAILED,
    EXIT_INTERRUPTED,
    EXIT_OK,
    EXIT_REJECTED,
    EXIT_TIMEOUT,
    EXIT_UNREACHABLE,
    MagcalOptions,
)
from navbridge.exits import exit_help

DESCRIPTION = f"""\
Compass calibration of a running navbridge daemon, over MAVLink (never the serial port).

  start   send MAV_CMD_DO_START_MAG_CAL, show each compass's progress, print the result;
          Ctrl-C or --timeout sends CANCEL
  cancel  send MAV_CMD_DO_CANCEL_MAG_CAL and print the answer
  accept  send MAV_CMD_DO_ACCEPT_MAG_CAL (after start --no-autosave) and print the answer
  status  show the calibration messages for --timeout s (default {DEFAULT_STATUS_TIMEOUT:g}) or
          until a calibration under way ends; exits {EXIT_OK} whenever the daemon answered

The default --connect {DEFAULT_CONNECT} listens like a ground station, where
`navbridge run --out udp:127.0.0.1:14550` sends (stop QGroundControl first, or give the daemon a
second --out). For a daemon endpoint udpin:HOST:PORT use --connect udpout:HOST:PORT.
"""

EXIT_HELP = exit_help(
    [
        (EXIT_OK, "success (start: every compass calibrated; cancel, accept: ACCEPTED)"),
        (EXIT_FAILED, "start: a compass failed, or the device stopped answering"),
        (EXIT_CANCELLED, "start: the calibration was cancelled by another ground station"),
        (EXIT_TIMEOUT, "start: no result within --timeout (the calibration is then cancelled)"),
        (
            EXIT_REJECTED,
            "the daemon did not accept the command (DENIED, TEMPORARILY_REJECTED, ...)",
        ),
        (EXIT_UNREACHABLE, "the daemon cannot be reached, or stopped answering"),
        (EXIT_CONFIG, "a bad option"),
        (EXIT_INTERRUPTED, "interrupted (start: after sending CANCEL)"),
    ]
)


def compass_mask(text: str) -> int:
    value = int(text, 0)  # 5, 0b101 and 0x5 alike
    if not 0 <= value <= 255:
        raise ValueError(text)
    return value


def seconds(text: str) -> float:
    value = float(text)
    if not value >= 0 or value == float("inf"):
        raise ValueError(text)
    return value


def mavlink_id(text: str) -> int:
    value = int(text)
    if not 1 <= value <= 255:
        raise ValueError(text)
    return value


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The ``magcal`` subcommand's arguments."""
    parser.add_argument("action", choices=ACTIONS, help="what to do")
    parser.add_argument(
        "--connect",
        default=DEFAULT_CONNECT,
        metavar="ENDPOINT",
        help=f"pymavlink network endpoint to reach the daemon (default {DEFAULT_CONNECT})",
    )
    parser.add_argument(
        "--mask",
        type=compass_mask,
        default=0,
        metavar="M",
        help="compass bit mask for start and accept, e.g. 0b011 (default 0: all)",
    )
    parser.add_argument(
        "--no-autosave",
        action="store_true",
        help="start: do not save the result (save it with `accept`)",
    )
    parser.add_argument("--retry", action="store_true", help="start: a failed attempt starts again")
    parser.add_argument(
        "--delay", type=seconds, default=0.0, metavar="S", help="start: begin after S seconds"
    )
    parser.add_argument(
        "--timeout",
        type=seconds,
        metavar="S",
        help=f"start: give up (and cancel) after S s (default {DEFAULT_START_TIMEOUT:g}); "
        f"status: watch for S s (default {DEFAULT_STATUS_TIMEOUT:g})",
    )
    parser.add_argument(
        "--system",
        type=mavlink_id,
        metavar="N",
        help="the daemon's system id (default: the first seen)",
    )
    parser.add_argument(
        "--component",
        type=mavlink_id,
        metavar="N",
        help="the daemon's component id (default: that of its HEARTBEAT)",
    )


def run(args: argparse.Namespace) -> int:
    from navbridge.clients import magcal

    return magcal.run(MagcalOptions.from_args(args))


COMMAND = Command(
    name="magcal",
    help="compass calibration of a running daemon (start, cancel, accept, status)",
    description=DESCRIPTION,
    epilog=EXIT_HELP,
    add_arguments=add_arguments,
    run=run,
)
