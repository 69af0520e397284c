"""GPS time from the frame's clock fields, the 10-bit week resolved against the host clock."""

from __future__ import annotations

from datetime import UTC, datetime, timedelta

import pytest
from hypothesis import given
from hypothesis import strategies as st

from navbridge.mavlink.gpstime import (
    GPS_EPOCH_UNIX,
    GPS_UTC_LEAP_SECONDS,
    SECONDS_PER_WEEK,
    frame_gps_time,
    gps_to_unix_usec,
    nav_gps_time,
    resolve_gps_time,
    time_of_week_usec,
)

GPS_EPOCH = datetime(1980, 1, 6, tzinfo=UTC)


def utc(*args: int) -> float:
    """The UNIX time of a UTC date and time."""
    return datetime(*args, tzinfo=UTC).timestamp()  # type: ignore[misc]


def as_datetime(unix_usec: int) -> datetime:
    return datetime(1970, 1, 1, tzinfo=UTC) + timedelta(microseconds=unix_usec)


def test_constants() -> None:
    assert GPS_EPOCH.timestamp() == GPS_EPOCH_UNIX
    assert GPS_UTC_LEAP_SECONDS == 18


def test_exact_known_conversion() -> None:
    # GPS week 2048 starts 2019-04-07T00:00:00 GPS, which is 2019-04-06T23:59:42 UTC.
    t = resolve_gps_time(0, 0, 0, 0, 0, 0, unix_now=utc(2019, 4, 7, 12))
    assert t is not None
    assert t.week == 2048
    assert t.tow_usec == 0
    assert as_datetime(t.unix_usec) == datetime(2019, 4, 6, 23, 59, 42, tzinfo=UTC)
    assert t.unix_usec == 1_554_595_182_000_000


def test_time_of_week_adds_up_the_fields() -> None:
    t = resolve_gps_time(200, 3, 14, 15, 9, 265, unix_now=utc(2025, 6, 1))
    assert t is not None
    assert t.tow_usec == (3 * 86400 + 14 * 3600 + 15 * 60 + 9) * 1_000_000 + 265_000
    expected = GPS_EPOCH + timedelta(weeks=t.week, days=3, hours=14, minutes=15, seconds=9)
    expected += timedelta(milliseconds=265) - timedelta(seconds=18)
    assert as_datetime(t.unix_usec) == expected
    assert t.week % 1024 == 200


# The 2019 rollover: Saturday 2019-04-06 is in week 2047 (10-bit 1023), Sunday 2019-04-07 starts
# week 2048 (10-bit 0). The host clock may be on either side of the rollover.
HOSTS_2019 = [
    utc(2019, 4, 6, 23, 59, 0),
    utc(2019, 4, 7, 0, 0, 30),
    utc(2019, 4, 8),
    utc(2019, 1, 1),
    utc(2026, 1, 1),
]


@pytest.mark.parametrize("host", HOSTS_2019)
def test_2019_rollover_last_second_of_week_2047(host: float) -> None:
    t = resolve_gps_time(1023, 6, 23, 59, 59, 500, unix_now=host)
    assert t is not None
    assert t.week == 2047
    assert as_datetime(t.unix_usec) == datetime(2019, 4, 6, 23, 59, 41, 500_000, tzinfo=UTC)


@pytest.mark.parametrize("host", HOSTS_2019)
def test_2019_rollover_first_second_of_week_2048(host: float) -> None:
    t = resolve_gps_time(0, 0, 0, 0, 1, 0, unix_now=host)
    assert t is not None
    assert t.week == 2048
    assert as_datetime(t.unix_usec) == datetime(2019, 4, 6, 23, 59, 43, tzinfo=UTC)


# The next rollover: week 3072 (10-bit 0 again) starts 2038-11-21T00:00:00 GPS, so Saturday
# 2038-11-20 is the last day of week 3071 (10-bit 1023).
HOSTS_2038 = [utc(2038, 11, 20, 12), utc(2038, 11, 21, 0, 5), utc(2038, 12, 1), utc(2030, 1, 1)]


def test_2038_rollover_date() -> None:
    assert GPS_EPOCH + timedelta(weeks=3072) == datetime(2038, 11, 21, tzinfo=UTC)


@pytest.mark.parametrize("host", HOSTS_2038)
def test_2038_rollover_saturday(host: float) -> None:
    t = resolve_gps_time(1023, 6, 12, 0, 0, 0, unix_now=host)
    assert t is not None
    assert t.week == 3071
    assert as_datetime(t.unix_usec) == datetime(2038, 11, 20, 11, 59, 42, tzinfo=UTC)


@pytest.mark.parametrize("host", HOSTS_2038)
def test_2038_rollover_sunday(host: float) -> None:
    t = resolve_gps_time(0, 0, 0, 10, 0, 0, unix_now=host)
    assert t is not None
    assert t.week == 3072
    assert as_datetime(t.unix_usec) == datetime(2038, 11, 21, 0, 9, 42, tzinfo=UTC)


def _host_at_week(week: float) -> float:
    return GPS_EPOCH_UNIX + week * SECONDS_PER_WEEK - GPS_UTC_LEAP_SECONDS


@pytest.mark.parametrize(
    ("host_week", "expected"),
    [
        (2300, 2300),
        (2300 + 511, 2300),  # the host is up to 512 weeks later: still this week
        (2300 - 511, 2300),  # or earlier
        (2300 + 513, 2300 + 1024),  # beyond that, the nearest epoch is the next one
        (2300 - 513, 2300 - 1024),
    ],
)
def test_nearest_epoch_within_512_weeks(host_week: int, expected: int) -> None:
    t = resolve_gps_time(2300 % 1024, 2, 0, 0, 0, 0, unix_now=_host_at_week(host_week + 0.3))
    assert t is not None
    assert t.week == expected


@given(
    st.integers(0, 4000),
    st.integers(0, 604_799_999),
    st.floats(-511.9, 511.9),
)
def test_any_week_resolves_against_a_host_within_512_weeks(
    full_week: int, tow_ms: int, host_offset_weeks: float
) -> None:
    seconds, ms = divmod(tow_ms, 1000)
    day, rest = divmod(seconds, 86400)
    hh, rest = divmod(rest, 3600)
    mm, ss = divmod(rest, 60)
    host = _host_at_week(full_week + tow_ms / 1000 / SECONDS_PER_WEEK + host_offset_weeks)
    if host < _host_at_week(0):
        return  # the host clock is before the GPS epoch: see test_host_clock_before_gps_epoch
    t = resolve_gps_time(full_week % 1024, day, hh, mm, ss, ms, unix_now=host)
    assert t is not None
    assert t.week == full_week
    assert t.unix_usec == gps_to_unix_usec(full_week, tow_ms * 1000)


def test_full_week_in_the_field_is_reduced() -> None:
    host = utc(2025, 6, 1)
    assert resolve_gps_time(2365, 0, 0, 0, 0, 0, host) == resolve_gps_time(
        2365 % 1024, 0, 0, 0, 0, 0, host
    )


def test_host_clock_before_gps_epoch() -> None:
    # A board without an RTC that booted at 1970: never a time before the GPS epoch.
    t = resolve_gps_time(5, 0, 0, 0, 0, 0, unix_now=0.0)
    assert t is not None
    assert t.week == 5


@pytest.mark.parametrize(
    "fields",
    [
        (7, 0, 0, 0, 0),  # day
        (0, 24, 0, 0, 0),  # hour
        (0, 0, 60, 0, 0),  # minute
        (0, 0, 0, 61, 0),  # second
        (0, 0, 0, 0, 1000),  # millisecond
        (0, 0, 0, 0, -1),
    ],
)
def test_out_of_range_fields_are_unknown(fields: tuple[int, int, int, int, int]) -> None:
    assert time_of_week_usec(*fields) is None
    assert resolve_gps_time(100, *fields, unix_now=utc(2025, 1, 1)) is None


def test_leap_second_60_is_accepted() -> None:
    host = utc(2025, 1, 1)
    t60 = resolve_gps_time(100, 1, 12, 30, 60, 0, host)
    t0 = resolve_gps_time(100, 1, 12, 31, 0, 0, host)
    assert t60 is not None
    assert t60 == t0


@pytest.mark.parametrize("host", [float("nan"), float("inf"), float("-inf")])
def test_host_clock_not_finite_is_unknown(host: float) -> None:
    assert resolve_gps_time(100, 1, 12, 30, 0, 0, host) is None


def test_legacy_frame_has_no_time() -> None:
    assert frame_gps_time(None, None, 12, 0, 0, None, utc(2025, 1, 1)) is None
    assert frame_gps_time(0, 0, 0, 0, 0, 0, utc(2019, 4, 7)) is not None


# Frames on the wire across both rollovers, the host clock a second either side of the instant
# (2019-04-06T23:59:42Z and 2038-11-20T23:59:42Z, when GPS time reaches the new week): the
# bytes a unit sends, decoded, then resolved as the translator does.
ROLLOVERS = [
    # (last full week, UNIX time of the rollover instant)
    (2047, utc(2019, 4, 6, 23, 59, 42)),
    (3071, utc(2038, 11, 20, 23, 59, 42)),
]


@pytest.mark.parametrize(("week", "instant"), ROLLOVERS)
@pytest.mark.parametrize("host_offset", [-1.0, 1.0, -3600.0, 86400.0])
@pytest.mark.parametrize("side", ["saturday", "sunday"])
def test_frames_either_side_of_a_rollover(
    week: int, instant: float, host_offset: float, side: str
) -> None:
    import dataclasses

    from navbridge.nav.decoder import FrameDecoder
    from navbridge.nav.encoder import encode_nav_frame
    from navbridge.sim.device import SimulatedDevice

    base = SimulatedDevice(rate_hz=10).frame_at(0.0)
    if side == "saturday":  # the last second of the old week: 10-bit week 1023, day 6
        fields = dict(gps_week=week % 1024, gps_day=6, gps_hh=23, gps_mm=59, gps_ss=59, gps_ms=0)
        expected = instant - 1
    else:  # the first second of the new one: 10-bit week 0, day 0
        fields = dict(gps_week=(week + 1) % 1024, gps_day=0, gps_hh=0, gps_mm=0, gps_ss=0, gps_ms=0)
        expected = instant
    assert fields["gps_week"] == (1023 if side == "saturday" else 0)
    (frame,) = FrameDecoder().feed(encode_nav_frame(dataclasses.replace(base, **fields)))
    t = nav_gps_time(frame, unix_now=instant + host_offset)
    assert t is not None
    assert t.week == (week if side == "saturday" else week + 1)
    assert t.unix_usec == round(expected * 1_000_000)
