"""The exit statuses of every navbridge command, declared once.

They follow sysexits.h, so that systemd can tell a bad configuration (EX_CONFIG: the unit's
RestartPreventExitStatus, not restarted) from a failure worth a restart; docs/service.md has
the operator's table. Each command's --help lists the ones it can return (``exit_help``).
"""

from __future__ import annotations

from collections.abc import Sequence

EX_OK = 0  # done; the daemon: stopped by SIGTERM/SIGINT, or at the end of a --replay
EX_DATAERR = 65  # an input is not what it should be (a file that is not a capture)
EX_NOINPUT = 66  # an input file cannot be read
EX_UNAVAILABLE = 69  # something needed is not there: no daemon answers, an extra not installed
EX_SOFTWARE = 70  # an internal error (one line; --log-level debug shows the traceback)
EX_CANTCREAT = 73  # an output file cannot be created
EX_CONFIG = 78  # a bad configuration or flag: one line naming the key
EX_INTERRUPTED = 130  # 128 + SIGINT: Ctrl-C, or a second one that cut the daemon's stop short
EX_TERMINATED = 143  # 128 + SIGTERM: a second SIGTERM that cut the daemon's stop short


def exit_help(meanings: Sequence[tuple[int, str]]) -> str:
    """The "exit status:" section of a command's --help, one status and its meaning a line
    (a meaning may go on over further lines)."""
    lines = ["exit status:"]
    for status, meaning in meanings:
        first, *more = meaning.split("\n")
        lines.append(f"  {status:<5}{first}")
        lines += [f"       {line}" for line in more]
    return "\n".join(lines) + "\n"
