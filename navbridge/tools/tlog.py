"""``navbridge run --tlog FILE``: what the bridge sends, as a MAVLink telemetry log.

A tlog is the ground stations' own format (MAVProxy, Mission Planner, QGroundControl): every
MAVLink packet as sent, each after an 8-byte big-endian UNIX time in microseconds. pymavlink's
``mavutil.mavlink_connection("FILE.tlog")``, mavlogdump and MAVExplorer read it.

:class:`TlogWriter` is a Bridge sink: the bridge hands it the bytes of every message it packed,
once, whatever the number of endpoints, so the log holds exactly what the ground stations were
sent. The time is the bridge's wall clock: the host's, or a replayed capture's (so a tlog made
from a replay carries the times of the flight). Like the recorder it never overwrites a file:
an existing FILE is kept and the log goes to FILE's first free numbered name (``STEM.1.tlog``),
and when a file would grow past ``max_bytes`` it goes on in the next free name. It rotates only
between records, so every file ends on a whole packet and reads back alone.
"""

from __future__ import annotations

import logging
import struct
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from navbridge.tools.rotation import DEFAULT_MAX_BYTES, open_new

log = logging.getLogger("navbridge.tlog")

_TIMESTAMP = struct.Struct(">Q")
FLUSH_INTERVAL = 1.0  # s: a killed daemon loses at most about this much of the log


class TlogWriter:
    """Appends each packed message, time-stamped, to a telemetry log."""

    def __init__(
        self,
        path: Path,
        max_bytes: int = DEFAULT_MAX_BYTES,
        wall_clock: Callable[[], float] = time.time,
        flush_clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.max_bytes = max_bytes
        self.wall_clock = wall_clock
        self._flush_clock = flush_clock
        self._base = path
        self._next = 0  # the number to try next
        self.files: list[Path] = []  # every file written, in order
        self.messages = 0
        self._open()
        self._next_flush = flush_clock() + FLUSH_INTERVAL

    def _open(self) -> None:
        self._file, self.path, self._next = open_new(self._base, self._next)
        self._size = 0
        self.files.append(self.path)
        log.info("telemetry log to %s", self.path)

    def __call__(self, packet: bytes, message: Any = None) -> None:
        """The Bridge sink: (packed bytes, the message)."""
        if self._file.closed:
            return
        record = _TIMESTAMP.pack(round(self.wall_clock() * 1e6)) + packet
        if self.max_bytes and self._size and self._size + len(record) > self.max_bytes:
            self._file.close()
            self._open()
        self._file.write(record)
        self._size += len(record)
        self.messages += 1
        now = self._flush_clock()
        if now >= self._next_flush:
            self._file.flush()
            self._next_flush = now + FLUSH_INTERVAL

    def close(self) -> None:
        if not self._file.closed:
            self._file.close()
