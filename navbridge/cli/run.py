"""``navbridge run``: the configuration and the flags -> the daemon (lifecycle.run_daemon).

The flags ``--record``, ``--tlog``, ``--record-max-size`` and ``--tlog-max-size`` override the
configuration's [record] section, ``--web`` its [web] listen, ``--state-dir`` its [mavlink]
state_dir; ``--replay FILE`` makes a capture the serial source.
"""

from __future__ import annotations

import argparse
import asyncio
import signal
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

from navbridge.cli.common import Command, add_rotation_argument, setup_logging
from navbridge.cli.simulate import add_vehicle_arguments
from navbridge.config import Config, load_config
from navbridge.config_errors import ConfigError, blame, config_origin
from navbridge.exits import (
    EX_CANTCREAT,
    EX_CONFIG,
    EX_DATAERR,
    EX_NOINPUT,
    EX_OK,
    EX_SOFTWARE,
    exit_help,
)
from navbridge.offline.inputs import ToolError, read_capture

if TYPE_CHECKING:
    from navbridge.capture.recording import Recording
    from navbridge.capture.replay import Replay

DEFAULT_CONFIG = Path("/etc/navbridge/navbridge.toml")

EXIT_HELP = exit_help(
    [
        (EX_OK, "stopped by SIGTERM or SIGINT (Ctrl-C), or at the end of a --replay"),
        (EX_DATAERR, "the --replay file is not a capture"),
        (EX_NOINPUT, "the --replay file cannot be read"),
        (EX_SOFTWARE, "an internal error (one line; --log-level debug shows the traceback)"),
        (EX_CANTCREAT, "the capture or tlog to record cannot be created"),
        (
            EX_CONFIG,
            "a bad configuration or flag, or an endpoint or metrics port that cannot be opened:"
            "\none line naming the key; systemd does not restart it",
        ),
    ]
)


def add_arguments(run: argparse.ArgumentParser) -> None:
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
        help="MAVLink endpoint udp:HOST:PORT, udpin:HOST:PORT, tcp:HOST:PORT (connect), "
        "tcpin:HOST:PORT (listen) or serial:PATH:BAUD[:rtscts]; repeat for several (replaces "
        "the file's endpoints)",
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
        "--web",
        metavar="HOST:PORT",
        help="serve the web console at http://HOST:PORT/ (PORT alone: on 127.0.0.1; docs/web.md)",
    )
    run.add_argument(
        "--state-dir",
        type=Path,
        metavar="DIR",
        help="where the daemon keeps its files: the signing timestamps and the web console's "
        "recordings (default: the configuration's [mavlink] state_dir, else /var/lib/navbridge)",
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
    add_vehicle_arguments(run, "--sim-")
    _add_recording_arguments(run)


def _add_recording_arguments(run: argparse.ArgumentParser) -> None:
    group = run.add_argument_group("recording and replay (see docs/tools.md)")
    group.add_argument(
        "--record",
        type=Path,
        metavar="FILE",
        help="also write the serial bytes, time-stamped, to a capture FILE (e.g. flight.navcap; "
        "never overwritten; default: the configuration's [record] capture, else none)",
    )
    add_rotation_argument(
        group, "--record-max-size", None, "the configuration's [record] capture_max_size, else 64M"
    )
    group.add_argument(
        "--tlog",
        type=Path,
        metavar="FILE",
        help="also write every MAVLink message sent to a telemetry log FILE (e.g. flight.tlog; "
        "never overwritten; default: the configuration's [record] tlog, else none)",
    )
    add_rotation_argument(
        group,
        "--tlog-max-size",
        None,
        "the configuration's [record] tlog_max_size, else 64M",
        "telemetry log",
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


def _cal_duration(text: str) -> float:
    value = float(text)
    # The simulated compass waits 1 s before it starts (sim.calibration.CalibrationTiming).
    if not 1.0 < value < float("inf"):
        raise argparse.ArgumentTypeError(f"{text}: must be more than 1 s")
    return value


def _speed(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = float("nan")
    if not 0 < value < float("inf"):
        raise argparse.ArgumentTypeError(f"{text}: must be a number more than 0, e.g. 0.5 or 10")
    return value


# The flags of `run` that set a configuration key: (the argparse attribute, the key, the flag).
FLAG_KEYS = (
    ("serial", "serial.port", "--serial"),
    ("baud", "serial.baud", "--baud"),
    ("out", "mavlink.endpoints", "--out"),
    ("mqtt", "mqtt.url", "--mqtt"),
    ("metrics", "metrics.listen", "--metrics"),
    ("web", "web.listen", "--web"),
    ("state_dir", "mavlink.state_dir", "--state-dir"),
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
    """The configuration keys the flags given set, each with its flag (config_errors.blame)."""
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
        from navbridge.mqtt.broker import broker_settings, topic_base

        broker_settings(config.mqtt)
        topic_base(config.mqtt)
    if config.mavlink.signing:
        from navbridge.adapters.signing_files import read_key

        read_key(config.mavlink)
    if config.web.listen and config.web.password_file is not None:
        from navbridge.web.server import read_password

        read_password(config.web.password_file)


def run(args: argparse.Namespace) -> int:
    # SIGHUP reloads once the daemon runs (lifecycle.run_daemon); until then it must not kill it.
    signal.signal(signal.SIGHUP, signal.SIG_IGN)
    config = _config_for_run(args)
    try:
        return _run(args, config)
    except ConfigError as exc:  # found at start, after loading: said as loading says it
        origin = config_origin(_config_path(args), _overrides(args))
        raise blame(str(exc), origin, _flags(args)) from None


def _replay(args: argparse.Namespace, config: Config) -> Replay | None:
    """The capture to replay as the serial source, read (and checked) now, so that a bad file
    fails before anything opens; None without --replay."""
    if args.replay is None:
        if args.speed is not None or args.max_speed:
            raise ToolError("--speed and --max-speed need --replay FILE", EX_CONFIG)
        return None
    if args.simulate or args.serial is not None:
        other = "--simulate" if args.simulate else "--serial"
        raise ToolError(f"--replay FILE is the serial source: drop {other}", EX_CONFIG)
    from navbridge.capture.replay import Replay

    capture = read_capture(args.replay)
    speed = None if args.max_speed else (args.speed or 1.0)
    return Replay(capture, str(args.replay), speed, config.serial.start_baud)


def _recording(config: Config) -> Recording | None:
    """The capture and tlog the configuration's [record] (which the flags have overridden)
    asks for; None when neither."""
    record = config.record
    if record.capture is None and record.tlog is None:
        return None
    from navbridge.capture.recording import Recording

    return Recording(record.capture, record.capture_max_size, record.tlog, record.tlog_max_size)


def _run(args: argparse.Namespace, config: Config) -> int:
    check_at_start(config)  # before the simulator, the endpoints or anything else opens
    replay = _replay(args, config)
    recording = _recording(config)
    from navbridge.adapters.loop_lag import LoopLag
    from navbridge.capture.recording import CannotRecord
    from navbridge.daemon import StartupError
    from navbridge.lifecycle import run_daemon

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
            vehicle=args.sim_vehicle,
            heading=args.sim_heading,
            origin=args.sim_origin,
            follow=args.sim_follow,
            # The simulated unit has the heading module the configuration says is fitted.
            dual_antenna=config.device.dual_antenna,
        )
        try:
            simulate.fault_config()
            simulate.make_vehicle()
        except ValueError as exc:  # "--fault X: ...", which is --sim-fault here
            print(f"navbridge: --sim-{str(exc).removeprefix('--')}", file=sys.stderr)
            return EX_CONFIG
        try:
            simulate.device(0.0)
        except ValueError as exc:
            print(f"navbridge: --sim-rate: {exc}", file=sys.stderr)
            return EX_CONFIG
    try:
        lag = LoopLag()  # asyncio's loop, its selector timing each pass of callbacks
        with asyncio.Runner(loop_factory=lag.new_loop) as runner:
            return runner.run(run_daemon(config, simulate, recording, replay, lag))
    except StartupError as exc:
        print(f"navbridge: {exc}", file=sys.stderr)
        return EX_CONFIG
    except CannotRecord as exc:
        raise ToolError(str(exc), EX_CANTCREAT) from None
    finally:
        # The daemon has stopped (or never started): a late signal, such as a second Ctrl-C,
        # must not turn the exit status into death by that signal.
        for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
            signal.signal(sig, signal.SIG_IGN)


COMMAND = Command(
    name="run",
    help="run the bridge",
    description="Run the bridge.",
    epilog=EXIT_HELP,
    add_arguments=add_arguments,
    run=run,
)
