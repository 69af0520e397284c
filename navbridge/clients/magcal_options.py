"""What ``navbridge magcal`` is asked to do and the exit statuses it answers with.

Apart from the client (magcal.py), which imports pymavlink and rich, so that the command's
--help (cli/magcal.py) stays quick.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass

from navbridge.exits import EX_CONFIG, EX_INTERRUPTED, EX_OK, EX_UNAVAILABLE

DEFAULT_CONNECT = "udpin:127.0.0.1:14550"
DEFAULT_START_TIMEOUT = 300.0  # s: a real calibration takes a minute or two of waving
DEFAULT_STATUS_TIMEOUT = 5.0

# The command's own statuses below 64, and the shared ones (navbridge/exits.py).
EXIT_OK = EX_OK
EXIT_FAILED = 1  # a compass failed (or the device went silent)
EXIT_CANCELLED = 2  # another ground station cancelled the calibration
EXIT_TIMEOUT = 3  # no result within --timeout (the calibration is cancelled)
EXIT_REJECTED = 4  # the daemon answered the command with something other than ACCEPTED
EXIT_UNREACHABLE = EX_UNAVAILABLE  # no HEARTBEAT, no COMMAND_ACK, or the daemon went quiet
EXIT_CONFIG = EX_CONFIG  # a bad option
EXIT_INTERRUPTED = EX_INTERRUPTED  # Ctrl-C (after a CANCEL, if a calibration was started)

ACTIONS = ("start", "cancel", "accept", "status")


@dataclass(slots=True)
class MagcalOptions:
    """The options of ``navbridge magcal``, one field per flag."""

    action: str
    connect: str = DEFAULT_CONNECT
    mask: int = 0  # 0: every compass the device calibrates
    autosave: bool = True
    retry: bool = False
    delay: float = 0.0
    timeout: float | None = None  # None: the action's default
    system: int | None = None  # the daemon's ids; None: from its first HEARTBEAT
    component: int | None = None

    @classmethod
    def from_args(cls, args: argparse.Namespace) -> MagcalOptions:
        return cls(
            action=args.action,
            connect=args.connect,
            mask=args.mask,
            autosave=not args.no_autosave,
            retry=args.retry,
            delay=args.delay,
            timeout=args.timeout,
            system=args.system,
            component=args.component,
        )
