"""The ``navbridge`` command: subcommands -> configuration -> the daemon or a tool.

Exit statuses follow sysexits.h, so systemd can tell a bad configuration (78, EX_CONFIG: do not
restart) from a crash. No traceback reaches a user: unexpected errors print one line (the whole
traceback with --log-level debug) and exit 70 (EX_SOFTWARE).
"""

from __future__ import annotations

import argparse
import asyncio
import logging
import signal
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any, NoReturn

from navbridge import __version__
from navbridge.config import (
    EX_CONFIG,
    MAX_BAUD,
    MIN_BAUD,
    Config,
    ConfigError,
    blame,
    config_origin,
    load_config,
)
from navbridge.tools.commands import (
    TOOL_NAMES,
    ToolError,
    add_run_arguments,
    add_tool_commands,
    run_tool,
    run_tools,
)
from navbridge.tools.inputs import EX_CANTCREAT, EX_DATAERR, EX_NOINPUT

EX_OK = 0
EX_SOFTWARE = 70

DEFAULT_CONFIG = Path("/etc/navbridge/navbridge.toml")

RUN_EXIT_HELP = f"""\
exit status:
  {EX_OK}    stopped by SIGTERM or SIGINT (Ctrl-C), or at the end of a --replay
  {EX_DATAERR}   the --replay file is not a capture
  {EX_NOINPUT}   the --replay file cannot be read
  {EX_SOFTWARE}   an internal error (one line; --log-level debug shows the traceback)
  {EX_CANTCREAT}   the capture or tlog to record cannot be created
  {EX_CONFIG}   a bad configuration or flag, or an endpoint or metrics port that cannot be opened:
       one line naming the key; systemd does not restart it
"""
CHECK_EXIT_HELP = f"""\
exit status:
  {EX_OK}    valid (a serial port path that is not there now is said: the daemon waits for it)
  {EX_CONFIG}   not valid: one line naming the key, or the file that cannot be read
"""


class _Parser(argparse.ArgumentParser):
    """argparse that reports a bad flag in one line with EX_CONFIG, like a bad file."""

    def error(self, message: str) -> NoReturn:
        self.exit(EX_CONFIG, f"{self.prog}: {message} (see --help)\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="navbridge",
        description="Bridge a NAV30/NAV40/NAV50 GPS/INS unit to MAVLink 2 over UDP.",
    )
    parser.add_argument("--version", action="version", version=f"navbridge {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)

    run = sub.add_parser(
        "run",
        help="run the bridge",
        description="Run the bridge.",
        epilog=RUN_EXIT_HELP,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    run.add_argument(
        "--config",
        type=Path,
        metavar="FILE",
        help=f"TOML configuration (default: {DEFAULT_CONFIG} if it exists)",
    )
    run.add_argument("--serial", metavar="PORT_OR_URL", help="device path or pyserial URL")
    run.add_argument(
        "--baud", metavar="N|auto", help='serial baud rate, or "auto" to search for it'
    )
    run.add_argument(
        "--out",
        action="append",
        metavar="ENDPOINT",
        help="MAVLink endpoint udp:HOST:PORT or udpin:HOST:PORT; repeat for several "
        "(replaces the file's endpoints)",
    )
    run.add_argument(
        "--mqtt",
        metavar="URL",
        help="MQTT broker mqtt://[user@]host[:port] or mqtts://...; the password comes from "
        "mqtt.password_file or NAVBRIDGE_MQTT_PASSWORD",
    )
    run.add_argument(
        "--metrics",
        metavar="HOST:PORT",
        help="serve Prometheus metrics at http://HOST:PORT/metrics",
    )
    run.add_argument(
        "--log-level",
        choices=["debug", "info", "warning", "error"],
        help="what is logged to stderr (default log_level, else info); debug also shows the "
        "traceback of an internal error",
    )
    run.add_argument(
        "--simulate",
        action="store_true",
        help="use the built-in simulated NAV device instead of a serial port",
    )
    run.add_argument(
        "--sim-rate",
        type=float,
        default=10.0,
        metavar="HZ",
        help="frame rate of the simulated device (default 10)",
    )
    run.add_argument(
        "--sim-cal-duration",
        type=_cal_duration,
        default=20.0,
        metavar="S",
        help="seconds a simulated compass calibration takes (default 20)",
    )
    run.add_argument(
        "--sim-fault",
        action="append",
        default=[],
        metavar="FAULT",
        help="a fault of the simulated device, as simulate --fault (e.g. magcal-fail=50)",
    )
    add_run_arguments(run)

    check = sub.add_parser(
        "check-config",
        help="validate a configuration file",
        description="Validate FILE as navbridge run would at start, without opening anything.",
        epilog=CHECK_EXIT_HELP,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    check.add_argument("file", type=Path, metavar="FILE", help="the TOML configuration to check")

    sim = sub.add_parser(
        "simulate",
        help="run a stand-alone simulated NAV device",
        description="A simulated NAV device on a pseudo-terminal or a TCP port.",
    )
    where = sim.add_mutually_exclusive_group()
    where.add_argument("--pty", action="store_true", help="on a new pseudo-terminal (default)")
    where.add_argument("--tcp", metavar="HOST:PORT", help="as a TCP server (socket://HOST:PORT)")
    sim.add_argument(
        "--rate", type=float, default=10.0, metavar="HZ", help="frames/s, 1-200 (default 10)"
    )
    sim.add_argument(
        "--baud",
        type=_baud,
        default=115200,
        metavar="N",
        help="the pty's baud rate, as set on a unit (default 115200); a pty is not slowed by "
        "it, but a rate too low for --rate is warned about",
    )
    sim.add_argument(
        "--length",
        type=int,
        default=122,
        choices=[116, 122, 134],
        help="frame length in bytes: 116 (firmware before 2019), 122 (default), 134 (with the "
        "vertical-mode attitude)",
    )
    sim.add_argument(
        "--model",
        default="NAV50",
        choices=["NAV30", "NAV40", "NAV50"],
        help="the unit model (default NAV50)",
    )
    sim.add_argument(
        "--fault",
        action="append",
        default=[],
        metavar="FAULT",
        help="inject a fault, e.g. noise=0.05, checksum=0.01, gps-loss=20:30, "
        "sensor=gyro, magcal-fail=60; repeatable",
    )
    sim.add_argument("--seed", type=int, default=None, help="random seed (default 0)")
    sim.add_argument("--link", type=Path, metavar="PATH", help="a symlink to the pty, kept at PATH")

    from navbridge.tools.magcal import DESCRIPTION, EXIT_HELP, add_arguments

    magcal = sub.add_parser(
        "magcal",
        help="compass calibration of a running daemon (start, cancel, accept, status)",
        description=DESCRIPTION,
        epilog=EXIT_HELP,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    add_arguments(magcal)
    add_tool_commands(sub)
    return parser


def _cal_duration(text: str) -> float:
    value = float(text)
    # The simulated compass waits 1 s before it starts (sim.calibration.CalibrationTiming).
    if not 1.0 < value < float("inf"):
        raise argparse.ArgumentTypeError(f"{text}: must be more than 1 s")
    return value


def _baud(text: str) -> int:
    # The range of serial.baud, for the simulator's flag.
    if not text.isdigit() or len(text) > 7 or not MIN_BAUD <= int(text) <= MAX_BAUD:
        raise argparse.ArgumentTypeError(f"{text}: not a baud rate ({MIN_BAUD} to {MAX_BAUD})")
    return int(text)


# The flags of `run` that set a configuration key: (the argparse attribute, the key, the flag).
FLAG_KEYS = (
    ("serial", "serial.port", "--serial"),
    ("baud", "serial.baud", "--baud"),
    ("out", "mavlink.endpoints", "--out"),
    ("mqtt", "mqtt.url", "--mqtt"),
    ("metrics", "metrics.listen", "--metrics"),
    ("log_level", "log_level", "--log-level"),
    ("record", "record.capture", "--record"),
    ("record_max_size", "record.capture_max_size", "--record-max-size"),
    ("tlog", "record.tlog", "--tlog"),
    ("tlog_max_size", "record.tlog_max_size", "--tlog-max-size"),
)


def _overrides(args: argparse.Namespace) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for attr, key, _ in FLAG_KEYS:
        value = getattr(args, attr)
        if value is not None:
            *sections, name = key.split(".")
            table = out
            for section in sections:
                table = table.setdefault(section, {})
            table[name] = value
    return out


def _flags(args: argparse.Namespace) -> dict[str, str]:
    """The configuration keys the flags given set, each with its flag (config.blame)."""
    return {key: flag for attr, key, flag in FLAG_KEYS if getattr(args, attr) is not None}


def _config_path(args: argparse.Namespace) -> Path | None:
    if args.config is None and DEFAULT_CONFIG.exists():
        return DEFAULT_CONFIG
    return args.config


def _config_for_run(args: argparse.Namespace) -> Config:
    return load_config(_config_path(args), _overrides(args), _flags(args))


def check_at_start(config: Config) -> None:
    """What the daemon checks of a valid configuration before it opens anything: the MQTT
    broker settings (the password file readable, no password in the URL, a topic-safe device
    id) and the signing key. ConfigError ("KEY: ...") when one is wrong."""
    if config.mqtt.url:
        from navbridge.adapters.mqtt import broker_settings, topic_base

        broker_settings(config.mqtt)
        topic_base(config.mqtt)
    if config.mavlink.signing:
        from navbridge.adapters.signing_files import read_key

        read_key(config.mavlink)


def setup_logging(level: str) -> None:
    # journald adds the time stamp and the unit; one line per event, nothing per frame.
    from navbridge.adapters.journal import JournalFormatter, is_journal

    fmt = "%(levelname)s %(name)s: %(message)s"
    handler = logging.StreamHandler(sys.stderr)
    journal = is_journal(sys.stderr)
    handler.setFormatter(JournalFormatter(fmt) if journal else logging.Formatter(fmt))
    logging.basicConfig(level=getattr(logging, level.upper()), handlers=[handler])


def _cmd_run(args: argparse.Namespace) -> int:
    # SIGHUP reloads once the daemon runs (app.run_daemon); until then it must not kill it.
    signal.signal(signal.SIGHUP, signal.SIG_IGN)
    config = _config_for_run(args)
    try:
        return _run(args, config)
    except ConfigError as exc:  # found at start, after loading: said as loading says it
        origin = config_origin(_config_path(args), _overrides(args))
        raise blame(str(exc), origin, _flags(args)) from None


def _run(args: argparse.Namespace, config: Config) -> int:
    check_at_start(config)  # before the simulator, the endpoints or anything else opens
    tools = run_tools(args, config)  # the capture to replay is read (and checked) here
    from navbridge.app import StartupError, run_daemon

    setup_logging(config.log_level)
    simulate = None
    if args.simulate:
        from navbridge.sim.serve import SimulatorOptions

        simulate = SimulatorOptions(
            pty=True,
            rate=args.sim_rate,
            baud=config.serial.start_baud,
            faults=args.sim_fault,
            cal_duration=args.sim_cal_duration,
        )
        try:
            simulate.fault_config()
        except ValueError as exc:  # "--fault X: ...", which is --sim-fault here
            print(f"navbridge: --sim-{str(exc).removeprefix('--')}", file=sys.stderr)
            return EX_CONFIG
        try:
            simulate.device(0.0)
        except ValueError as exc:
            print(f"navbridge: --sim-rate: {exc}", file=sys.stderr)
            return EX_CONFIG
    try:
        return asyncio.run(run_daemon(config, simulate, tools))
    except StartupError as exc:
        print(f"navbridge: {exc}", file=sys.stderr)
        return EX_CONFIG
    finally:
        # The daemon has stopped (or never started): a late signal, such as a second Ctrl-C,
        # must not turn the exit status into death by that signal.
        for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
            signal.signal(sig, signal.SIG_IGN)


def _cmd_check_config(args: argparse.Namespace) -> int:
    config = load_config(args.file)
    try:
        check_at_start(config)
    except ConfigError as exc:
        raise blame(str(exc), str(args.file)) from None
    port = config.serial.port
    endpoints = ", ".join(config.mavlink.endpoints) or "none"
    print(f"{args.file}: valid ({port} at {config.serial.baud} baud -> {endpoints})")
    if "://" not in port and not Path(port).exists():
        # Still valid: the daemon waits for a missing port (an adapter not plugged in yet).
        print(f"{args.file}: serial.port: {port} is not there now; navbridge run waits for it")
    return EX_OK


def _cmd_magcal(args: argparse.Namespace) -> int:
    from navbridge.tools.magcal import main as magcal_main

    return magcal_main(args)


def _cmd_simulate(args: argparse.Namespace) -> int:
    from navbridge.sim.serve import SimulatorOptions, run_simulator

    options = SimulatorOptions(
        pty=not args.tcp,
        tcp=args.tcp,
        rate=args.rate,
        baud=args.baud,
        length=args.length,
        model=args.model,
        faults=args.fault,
        seed=args.seed if args.seed is not None else 0,
        link=args.link,
    )
    try:
        options.device(0.0)  # every option checked before anything opens
        if options.tcp:
            options.tcp_address()
    except ValueError as exc:
        print(f"navbridge simulate: {exc}", file=sys.stderr)
        return EX_CONFIG
    setup_logging("info")
    return asyncio.run(run_simulator(options))


COMMANDS = {
    "run": _cmd_run,
    "check-config": _cmd_check_config,
    "simulate": _cmd_simulate,
    "magcal": _cmd_magcal,
    **dict.fromkeys(TOOL_NAMES, run_tool),
}


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return EX_OK
    debug = getattr(args, "log_level", None) == "debug"
    try:
        return COMMANDS[args.command](args)
    except ConfigError as exc:
        print(f"navbridge: config error: {exc}", file=sys.stderr)
        return EX_CONFIG
    except ToolError as exc:  # a tool's input, output or missing extra, in one line
        print(f"navbridge {args.command}: {exc}", file=sys.stderr)
        return exc.status
    except KeyboardInterrupt:
        return 130
    except Exception as exc:
        if debug:
            raise
        print(f"navbridge: internal error: {type(exc).__name__}: {exc}", file=sys.stderr)
        return EX_SOFTWARE
