"""The request limiter on its own: token buckets per source and overall, the time passed in."""

from __future__ import annotations

import os

os.environ.setdefault("MAVLINK20", "1")

from hypothesis import given, settings
from hypothesis import strategies as st

from navbridge.mavlink.dialect import mavlink
from navbridge.mavlink.request_limit import RequestLimiter, TokenBucket, is_request_for


def test_bucket_gives_its_burst_then_its_rate() -> None:
    bucket = TokenBucket(rate=10.0, burst=5.0, now=0.0)
    assert [bucket.take(0.0) for _ in range(7)] == [True] * 5 + [False] * 2
    assert bucket.take(0.1)  # one token back after 1/rate
    assert not bucket.take(0.1)
    assert sum(bucket.take(1.0 + i * 0.001) for i in range(20)) == 5  # never more than the burst


def test_bucket_survives_a_clock_going_backwards() -> None:
    bucket = TokenBucket(rate=1.0, burst=1.0, now=100.0)
    assert bucket.take(100.0)
    assert not bucket.take(50.0)  # no refill from a negative interval
    assert bucket.take(101.0)


def test_each_source_has_its_own_bucket() -> None:
    limiter = RequestLimiter(source_rate=1.0, source_burst=3.0, total_rate=100.0, total_burst=100.0)
    assert [limiter.allow("a", 0.0) for _ in range(5)] == [True] * 3 + [False] * 2
    assert limiter.allow("b", 0.0)  # a flood from "a" does not starve "b"
    assert limiter.stats.allowed == 4 and limiter.stats.dropped == 2


def test_the_total_bounds_invented_sources() -> None:
    limiter = RequestLimiter(source_rate=10.0, source_burst=10.0, total_rate=5.0, total_burst=20.0)
    allowed = sum(limiter.allow(("10.0.0.1", port), 0.0) for port in range(1000))
    assert allowed == 20
    # A refused request spends nothing: the next one of a fresh source is refused by the total
    # alone, and a second later exactly 5 more pass.
    allowed = sum(limiter.allow(("10.0.0.2", port), 1.0) for port in range(1000))
    assert allowed == 5


def test_the_source_table_stays_bounded() -> None:
    limiter = RequestLimiter(max_sources=8)
    for port in range(10_000):
        limiter.allow(("192.0.2.1", port), port * 0.001)
    assert limiter.sources == 8


@settings(max_examples=200, deadline=None)
@given(
    gaps=st.lists(st.floats(0.0, 0.5), min_size=1, max_size=300),
    sources=st.lists(st.integers(0, 3), min_size=300, max_size=300),
)
def test_never_more_than_burst_plus_rate_times_time(gaps: list[float], sources: list[int]) -> None:
    limiter = RequestLimiter(source_rate=10.0, source_burst=20.0, total_rate=25.0, total_burst=40.0)
    now = 0.0
    per_source = [0] * 4
    for gap, source in zip(gaps, sources, strict=False):
        now += gap
        per_source[source] += limiter.allow(source, now)
    for n in per_source:
        assert n <= 20 + 10.0 * now + 1e-9
    assert sum(per_source) <= 40 + 25.0 * now + 1e-9
    assert limiter.stats.allowed + limiter.stats.dropped == min(len(gaps), len(sources))


def test_what_counts_as_a_request_for_us() -> None:
    def long(ts: int, tc: int) -> object:
        return mavlink.MAVLink_command_long_message(ts, tc, 31000, 0, 0, 0, 0, 0, 0, 0, 0)

    assert is_request_for(long(1, 1), 1, 1)
    assert is_request_for(long(0, 0), 1, 1)  # broadcast
    assert is_request_for(long(1, 0), 1, 1)
    assert not is_request_for(long(2, 1), 1, 1)
    assert not is_request_for(long(1, 190), 1, 1)
    assert not is_request_for(mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3), 1, 1)
    # Parameter requests ask for answers too, and so does a TIMESYNC, which has no target.
    assert is_request_for(mavlink.MAVLink_param_request_list_message(1, 1), 1, 1)
    assert is_request_for(mavlink.MAVLink_timesync_message(0, 123), 1, 1)
