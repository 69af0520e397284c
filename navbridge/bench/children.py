"""Child processes that end with the process that started them.

The benchmark (and the test suite) start real daemons, relays and brokers on ptys and ports. One
left behind by a parent that was killed outright goes on reading whatever pty later gets its
path, and steals the bytes of the next run. ``die_with_parent`` is a ``preexec_fn`` that has the
kernel send the child SIGTERM when its parent dies (Linux's PR_SET_PDEATHSIG); elsewhere it
does nothing.
"""

from __future__ import annotations

import ctypes
import signal
import sys

PR_SET_PDEATHSIG = 1


def die_with_parent() -> None:
    """In a child about to exec: SIGTERM when the thread that forked it exits."""
    if not sys.platform.startswith("linux"):
        return
    libc = ctypes.CDLL(None, use_errno=True)
    libc.prctl(PR_SET_PDEATHSIG, signal.SIGTERM)
