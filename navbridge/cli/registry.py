"""The tools' command-line interface: ``record``, ``decode``, ``plot``, ``monitor`` and the
``run`` flags ``--record``, ``--tlog``, ``--replay`` (the first two, ``--record-max-size`` and
``--tlog-max-size`` override the configuration's [record] section). Imports nothing heavy: each
command's module (and numpy, matplotlib) is loaded only when that command runs, so
``navbridge --help`` is quick.
"""

from __future__ import annotations

import argparse
import importlib
from pathlib import Path
from typing import TYPE_CHECKING, Any

from navbridge.tools.inputs import ToolError

if TYPE_CHECKING:
    from navbridge.config import Config

EX_CONFIG = 78


def _speed(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = float("nan")
    if not 0 < value < float("inf"):
        raise argparse.ArgumentTypeError(f"{text}: must be a number more than 0, e.g. 0.5 or 10")
    return value


def add_run_arguments(run: argparse.ArgumentParser) -> None:
    """``navbridge run``'s flags for recording, replay and telemetry logs."""
    from navbridge.tools.rotation import add_rotation_argument

    group = run.add_argument_group("recording and replay (see docs/tools.md)")
    group.add_argument(
        "--record",
        type=Path,
        metavar="FILE",
        help="also write the serial bytes, time-stamped, to a capture FILE (never overwritten; "
        "default record.capture)",
    )
    add_rotation_argument(  # type: ignore[arg-type]
        group, "--record-max-size", None, "record.capture_max_size, else 64M"
    )
    group.add_argument(
        "--tlog",
        type=Path,
        metavar="FILE",
        help="also write every MAVLink message sent to a telemetry log FILE (.tlog; default "
        "record.tlog)",
    )
    add_rotation_argument(  # type: ignore[arg-type]
        group, "--tlog-max-size", None, "record.tlog_max_size, else 64M", "telemetry log"
    )
    group.add_argument(
        "--replay",
        type=Path,
        metavar="FILE",
        help="use a capture (or raw dump) as the serial source; stop at its end",
    )
    pace = group.add_mutually_exclusive_group()
    pace.add_argument(
        "--speed", type=_speed, metavar="X", help="replay X times as fast (default 1)"
    )
    pace.add_argument(
        "--max-speed", action="store_true", help="replay as fast as possible, times kept"
    )


def run_tools(args: argparse.Namespace, config: Config) -> Any:
    """The RunTools that the flags and the configuration's [record] (which the flags have
    overridden) ask for, checked and loaded; None when there are none."""
    replay = args.replay
    if replay is None and (args.speed is not None or args.max_speed):
        raise ToolError("--speed and --max-speed need --replay FILE", EX_CONFIG)
    if replay is not None and (args.simulate or args.serial is not None):
        other = "--simulate" if args.simulate else "--serial"
        raise ToolError(f"--replay FILE is the serial source: drop {other}", EX_CONFIG)
    record = config.record
    if replay is None and record.capture is None and record.tlog is None:
        return None
    from navbridge.tools.attach import RunTools

    tools = RunTools(
        record=record.capture,
        record_max_bytes=record.capture_max_size,
        replay=replay,
        speed=None if args.max_speed else (args.speed or 1.0),
        tlog=record.tlog,
        tlog_max_bytes=record.tlog_max_size,
    )
    tools.load()
    return tools


TOOL_NAMES = ("record", "decode", "plot", "monitor")


def run_tool(args: argparse.Namespace) -> int:
    """Run the tool ``args.command`` (one of TOOL_NAMES)."""
    module = importlib.import_module(f"navbridge.tools.{args.command}")
    return int(module.main(args))


def add_tool_commands(sub: Any) -> None:
    """Add the tools' subcommands (TOOL_NAMES) to the subparsers ``sub``."""
    from navbridge.tools import decode, monitor, plot, record

    tools = (
        ("record", record, "record a NAV device's serial output to a capture file"),
        ("decode", decode, "decode a capture or raw dump to CSV or JSONL"),
        ("plot", plot, "plot a capture or a tlog on one page (PNG, PDF, SVG)"),
        ("monitor", monitor, "live terminal view of a running daemon"),
    )
    for name, module, summary in tools:
        module.add_arguments(
            sub.add_parser(
                name,
                help=summary,
                description=module.DESCRIPTION,
                formatter_class=argparse.RawDescriptionHelpFormatter,
            )
        )
