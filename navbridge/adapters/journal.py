"""Log levels the journal understands: a ``<N>`` syslog priority before each line on stderr.

Under systemd, stderr is a stream to journald, which reads such a prefix as the line's priority
(sd-daemon(3)), so ``journalctl -u navbridge -p warning`` shows the warnings and errors only.
systemd names that stream in $JOURNAL_STREAM ("DEVICE:INODE"); anywhere else (a terminal, a
file, a pipe) the lines stay plain.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Mapping
from typing import TextIO

# syslog priorities: LOG_ERR, LOG_WARNING, LOG_INFO, LOG_DEBUG.
_PRIORITY = {logging.CRITICAL: 2, logging.ERROR: 3, logging.WARNING: 4, logging.INFO: 6}


def priority(levelno: int) -> int:
    for level, prio in _PRIORITY.items():  # highest level first
        if levelno >= level:
            return prio
    return 7


def is_journal(stream: TextIO, environ: Mapping[str, str] = os.environ) -> bool:
    """Whether ``stream`` is the journal stream systemd gave this process."""
    device, _, inode = environ.get("JOURNAL_STREAM", "").partition(":")
    try:
        st = os.fstat(stream.fileno())
        return (st.st_dev, st.st_ino) == (int(device), int(inode))
    except (ValueError, OSError):  # unset, malformed, or a stream without a descriptor
        return False


class JournalFormatter(logging.Formatter):
    """Every line of a record (a traceback's too) with the record's priority."""

    def format(self, record: logging.LogRecord) -> str:
        prefix = f"<{priority(record.levelno)}>"
        return "\n".join(prefix + line for line in super().format(record).splitlines())
