"""The one list of ``navbridge`` commands, in the order `navbridge --help` shows them, and the
parser built from it. Each command is a module of this package with its ``COMMAND``."""

from __future__ import annotations

import argparse

from navbridge import __version__
from navbridge.cli.check_config import COMMAND as CHECK_CONFIG
from navbridge.cli.common import Command, Parser
from navbridge.cli.decode import COMMAND as DECODE
from navbridge.cli.magcal import COMMAND as MAGCAL
from navbridge.cli.monitor import COMMAND as MONITOR
from navbridge.cli.plot import COMMAND as PLOT
from navbridge.cli.record import COMMAND as RECORD
from navbridge.cli.run import COMMAND as RUN
from navbridge.cli.simulate import COMMAND as SIMULATE

COMMANDS: tuple[Command, ...] = (RUN, CHECK_CONFIG, SIMULATE, MAGCAL, RECORD, DECODE, PLOT, MONITOR)
BY_NAME = {command.name: command for command in COMMANDS}


def build_parser() -> argparse.ArgumentParser:
    parser = Parser(
        prog="navbridge",
        description="Bridge a NAV30/NAV40/NAV50 GPS/INS unit to MAVLink 2 over UDP.",
    )
    parser.add_argument("--version", action="version", version=f"navbridge {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=Parser)
    for command in COMMANDS:
        command.add_arguments(
            sub.add_parser(
                command.name,
                help=command.help,
                description=command.description,
                epilog=command.epilog,
                formatter_class=(
                    argparse.RawDescriptionHelpFormatter if command.raw else argparse.HelpFormatter
                ),
            )
        )
    return parser
