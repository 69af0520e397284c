"""The UTC time of the device's GPS clock, between its readings: docs/mavlink-mapping.md,
"Time" (SYSTEM_TIME, GPS_RAW_INT.time_usec). The GPS week and epoch are ``mavlink/gpstime.py``."""

from __future__ import annotations

import math

from navbridge.mavlink.gpstime import nav_gps_time
from navbridge.mavlink.units import UINT64_MAX
from navbridge.nav.frames import NavFrame


class GpsClock:
    """The latest resolved reading, as UNIX µs and the monotonic time of its frame, advanced by
    the monotonic time since."""

    __slots__ = ("_anchor",)

    def __init__(self) -> None:
        self._anchor: tuple[int, float] | None = None  # (UNIX µs, monotonic s)

    @property
    def known(self) -> bool:
        return self._anchor is not None

    def read(self, frame: NavFrame, at: float, unix_at: float) -> None:
        """The clock fields of ``frame``, received at ``at`` (host UTC ``unix_at``, which only
        resolves the 10-bit week); a reading that resolves to no time is ignored."""
        t = nav_gps_time(frame, unix_at)
        if t is not None:
            self._anchor = (t.unix_usec, at)

    def unix_usec(self, now: float) -> int:
        """UTC UNIX time in µs at ``now``, or 0 while it is not known."""
        anchor = self._anchor
        if anchor is None:
            return 0
        elapsed = (now - anchor[1]) * 1e6
        if not -math.inf < elapsed < math.inf:
            return 0
        # Integer µs plus the elapsed time, so the anchor itself stays exact.
        usec = anchor[0] + round(elapsed)
        return usec if 0 <= usec <= UINT64_MAX else 0
