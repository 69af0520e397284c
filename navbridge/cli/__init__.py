"""The ``navbridge`` command: one module per subcommand (run.py, decode.py, ...), listed once
in registry.py.

Exit statuses are navbridge/exits.py's. No traceback reaches a user: unexpected errors print one
line (the whole traceback with --log-level debug) and exit EX_SOFTWARE.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence

from navbridge.cli.registry import BY_NAME, build_parser
from navbridge.config import ConfigError
from navbridge.exits import EX_CONFIG, EX_INTERRUPTED, EX_OK, EX_SOFTWARE
from navbridge.offline.inputs import ToolError

__all__ = ["build_parser", "main"]


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return EX_OK
    debug = getattr(args, "log_level", None) == "debug"
    try:
        return BY_NAME[args.command].run(args)
    except ConfigError as exc:
        print(f"navbridge: config error: {exc}", file=sys.stderr)
        return EX_CONFIG
    except ToolError as exc:  # a tool's input, output or missing extra, in one line
        print(f"navbridge {args.command}: {exc}", file=sys.stderr)
        return exc.status
    except KeyboardInterrupt:
        return EX_INTERRUPTED
    except Exception as exc:
        if debug:
            raise
        print(f"navbridge: internal error: {type(exc).__name__}: {exc}", file=sys.stderr)
        return EX_SOFTWARE
