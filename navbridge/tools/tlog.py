"""``navbridge run --tlog FILE``: what the bridge sends, as a MAVLink telemetry log.

A tlog is the ground stations' own format (MAVProxy, Mission Planner, QGroundControl): every
MAVLink packet as sent, each after an 8-byte big-endian UNIX time in microseconds. pymavlink's
``mavutil.mavlink_connection("FILE.tlog")``, mavlogdump and MAVExplorer read it.

:class:`TlogWriter` is a Bridge sink: the bridge hands it the bytes of every message it packed,
once, whatever the number of endpoints, so the log holds exactly what the ground stations were
sent. The time is the bridge's wall clock: the host's, or a replayed capture's (so a tlog made
from a replay carries the times of the flight). Like the recorder it never overwrites a file:
an existing FILE is kept and the log goes to FILE's first free numbered name (``STEM.1.tlog``).
"""

from __future__ import annotations

import logging
import struct
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from navbridge.tools.record import numbered

log = logging.getLogger("navbridge.tlog")

_TIMESTAMP = struct.Struct(">Q")
FLUSH_INTERVAL = 1.0  # s: a killed daemon loses at most about this much of the log


class TlogWriter:
    """Appends each packed message, time-stamped, to a telemetry log."""

    def __init__(
        self,
        path: Path,
        wall_clock: Callable[[], float] = time.time,
        flush_clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.wall_clock = wall_clock
        self._flush_clock = flush_clock
        n = 0
        while True:
            candidate = numbered(path, n)
            try:
                self._file = open(candidate, "xb")  # noqa: SIM115 (closed in close())
            except FileExistsError:
                n += 1
                continue
            break
        self.path = candidate
        self.messages = 0
        self._next_flush = flush_clock() + FLUSH_INTERVAL
        log.info("telemetry log to %s", candidate)

    def __call__(self, packet: bytes, message: Any = None) -> None:
        """The Bridge sink: (packed bytes, the message)."""
        if self._file.closed:
            return
        self._file.write(_TIMESTAMP.pack(round(self.wall_clock() * 1e6)) + packet)
        self.messages += 1
        now = self._flush_clock()
        if now >= self._next_flush:
            self._file.flush()
            self._next_flush = now + FLUSH_INTERVAL

    def close(self) -> None:
        if not self._file.closed:
            self._file.close()
