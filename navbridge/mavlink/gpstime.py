"""GPS time from the NAV frame's clock fields, resolved against the host clock.

Frames of 122 bytes or more carry ``gps_week`` (10 bits: 0..1023, rolling over every 1024 weeks,
last on 2019-04-07 and next on 2038-11-21), ``gps_day`` (0..6), ``gps_hh:gps_mm:gps_ss`` and
``gps_ms``. Legacy 116-byte frames carry no week or day, so their time is unknown.

Decisions (the manual leaves these open; see nav-protocol.md):

- ``gps_hh:gps_mm:gps_ss`` is taken as GPS time of day, not UTC: together with ``gps_day`` and
  ``gps_week`` it forms a GPS week and time of week, which is how u-blox receivers report GPS
  time, and mixing a UTC time of day into a GPS week would be off by the leap seconds at every
  day boundary.
- The 10-bit week is resolved as gpsd does: of all the full weeks congruent to it modulo 1024,
  take the one nearest the host clock's (within ±512 weeks), never trusting the week alone. The
  comparison uses the whole GPS time (week and time of week), so a host clock a few seconds
  either side of a rollover still resolves correctly. A week field above 1023 (firmware sending
  the full week) is reduced modulo 1024 first: the answer is the same.
- A resolved time is never before the GPS epoch (1980-01-06): a host clock that has not been set
  (a board without RTC booting at 1970) would otherwise push it there.
- Any field out of range (day > 6, hh > 23, mm > 59, ss > 60, ms > 999), or a host clock that
  is not finite, makes the time unknown (None). ss = 60 is accepted, as u-blox does for a leap
  second, and simply counts as the next minute's 0 s.
- UTC = GPS − :data:`GPS_UTC_LEAP_SECONDS` (18 s since 2017-01-01; no leap second has been
  announced since). UNIX times here are UTC.

Times are returned as integer microseconds, so a conversion is exact rather than subject to the
~0.2 µs rounding of a float holding today's UNIX time.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from navbridge.nav.frames import NavFrame

import math
from typing import NamedTuple

GPS_EPOCH_UNIX = 315_964_800  # 1980-01-06T00:00:00Z, the start of GPS week 0
GPS_UTC_LEAP_SECONDS = 18  # GPS − UTC since 2017-01-01
SECONDS_PER_WEEK = 604_800
WEEK_ROLLOVER = 1024  # weeks in the 10-bit week counter's cycle
USEC = 1_000_000

_CYCLE_USEC = WEEK_ROLLOVER * SECONDS_PER_WEEK * USEC
_HALF_CYCLE_USEC = _CYCLE_USEC // 2


class GpsTime(NamedTuple):
    """A resolved GPS time."""

    week: int  # the full GPS week
    tow_usec: int  # microseconds into the week
    unix_usec: int  # the same instant as UTC UNIX time, microseconds

    @property
    def gps_usec(self) -> int:
        """Microseconds since the GPS epoch, in GPS time."""
        return self.week * SECONDS_PER_WEEK * USEC + self.tow_usec


def time_of_week_usec(day: int, hh: int, mm: int, ss: int, ms: int) -> int | None:
    """Microseconds into the GPS week, or None when a field is out of range."""
    if not (0 <= day <= 6 and 0 <= hh <= 23 and 0 <= mm <= 59 and 0 <= ss <= 60 and 0 <= ms <= 999):
        return None
    return ((day * 86400 + hh * 3600 + mm * 60 + ss) * 1000 + ms) * 1000


def gps_to_unix_usec(week: int, tow_usec: int) -> int:
    """The UTC UNIX time (µs) of GPS week ``week`` (full, not modulo 1024) + ``tow_usec``."""
    gps_usec = week * SECONDS_PER_WEEK * USEC + tow_usec
    return gps_usec + (GPS_EPOCH_UNIX - GPS_UTC_LEAP_SECONDS) * USEC


def unix_to_gps_usec(unix: float) -> int:
    """Microseconds since the GPS epoch, in GPS time, of the UTC UNIX time ``unix`` (s)."""
    return round((unix - GPS_EPOCH_UNIX + GPS_UTC_LEAP_SECONDS) * USEC)


def resolve_gps_time(
    week10: int, day: int, hh: int, mm: int, ss: int, ms: int, unix_now: float
) -> GpsTime | None:
    """The GPS time the clock fields mean, given the host's UTC UNIX time ``unix_now`` (s).

    None when a field is out of range or the host clock is not finite; see the module docstring.
    """
    tow = time_of_week_usec(day, hh, mm, ss, ms)
    if tow is None or week10 < 0 or not -math.inf < unix_now < math.inf:
        return None
    # The instant modulo one rollover cycle, then the cycle that puts it nearest the host clock.
    in_cycle = (week10 % WEEK_ROLLOVER) * SECONDS_PER_WEEK * USEC + tow
    host = unix_to_gps_usec(unix_now)
    cycles = (host - in_cycle + _HALF_CYCLE_USEC) // _CYCLE_USEC
    gps_usec = in_cycle + max(cycles, 0) * _CYCLE_USEC
    week, tow_usec = divmod(gps_usec, SECONDS_PER_WEEK * USEC)
    return GpsTime(week, tow_usec, gps_usec + (GPS_EPOCH_UNIX - GPS_UTC_LEAP_SECONDS) * USEC)


def frame_gps_time(
    gps_week: int | None,
    gps_day: int | None,
    gps_hh: int,
    gps_mm: int,
    gps_ss: int,
    gps_ms: int | None,
    unix_now: float,
) -> GpsTime | None:
    """:func:`resolve_gps_time` for a NavFrame's fields; None for legacy frames (no week)."""
    if gps_week is None or gps_day is None or gps_ms is None:
        return None
    return resolve_gps_time(gps_week, gps_day, gps_hh, gps_mm, gps_ss, gps_ms, unix_now)


def nav_gps_time(frame: NavFrame, unix_now: float) -> GpsTime | None:
    """:func:`frame_gps_time` of a decoded 0xD1 frame."""
    return frame_gps_time(
        frame.gps_week,
        frame.gps_day,
        frame.gps_hh,
        frame.gps_mm,
        frame.gps_ss,
        frame.gps_ms,
        unix_now,
    )
