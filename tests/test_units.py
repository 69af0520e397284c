"""The value helpers (units.py) and the rate limiter (rates.py)."""

from __future__ import annotations

import itertools
import math
import random
import struct

import pytest
from hypothesis import given
from hypothesis import strategies as st

from navbridge.mavlink.rates import RateLimiter
from navbridge.mavlink.units import (
    FLT_MAX,
    UINT16_MAX,
    cdeg_north_36000,
    clamp_int,
    euler_to_quaternion,
    f32,
    wrap_cdeg,
    wrap_deg,
    wrap_pi,
)

INF = math.inf
NAN = math.nan

# ---------------------------------------------------------------------------------------------
# clamp_int, f32


@pytest.mark.parametrize(
    ("value", "expected"),
    [
        (0.0, 0),
        (1.4, 1),
        (1.6, 2),
        (-1.6, 0),
        (65534.6, 65535),
        (70000.0, 65535),
        (-5.0, 0),
        (NAN, 99),
        (INF, 99),
        (-INF, 99),
        (1e300, 65535),
    ],
)
def test_clamp_int(value: float, expected: int) -> None:
    assert clamp_int(value, 0, 65535, 99) == expected


@given(st.floats(allow_nan=True, allow_infinity=True))
def test_clamp_int_always_an_int_in_range(value: float) -> None:
    n = clamp_int(value, -32768, 32767, 0)
    assert type(n) is int
    struct.pack("<h", n)  # what pymavlink does with it


@pytest.mark.parametrize("value", [NAN, INF, -INF, 3.5e38, -3.5e38, 1e300])
def test_f32_unpackable_is_nan(value: float) -> None:
    assert math.isnan(f32(value))


@given(st.floats(allow_nan=True, allow_infinity=True))
def test_f32_always_packs(value: float) -> None:
    struct.pack("<f", f32(value))


def test_f32_keeps_representable_values() -> None:
    assert f32(FLT_MAX) == FLT_MAX
    assert f32(-1.5) == -1.5
    assert f32(0.0) == 0.0


# ---------------------------------------------------------------------------------------------
# Angles


@pytest.mark.parametrize(
    ("rad", "cdeg"),
    [
        (0.0, 0),
        (-0.0001, 35999),  # -0.57 cdeg rounds to -1, i.e. 359.99 deg
        (-0.00001, 0),  # -0.06 cdeg rounds to 0, never to 36000
        (math.radians(359.996), 0),  # rounds up to 36000, which is north
        (2 * math.pi, 0),
        (math.pi / 2, 9000),
        (-math.pi / 2, 27000),
        (math.pi, 18000),
        (-math.pi, 18000),
        (5 * math.pi, 18000),
        (math.radians(123.456), 12346),
    ],
)
def test_wrap_cdeg(rad: float, cdeg: int) -> None:
    assert wrap_cdeg(rad) == cdeg


@pytest.mark.parametrize("rad", [NAN, INF, -INF])
def test_wrap_cdeg_unknown(rad: float) -> None:
    assert wrap_cdeg(rad) == UINT16_MAX
    assert wrap_deg(rad) == 0
    assert cdeg_north_36000(rad) == 0
    assert math.isnan(wrap_pi(rad))


@given(st.floats(min_value=-1e300, max_value=1e300))
def test_wrapped_angles_in_range(rad: float) -> None:
    assert 0 <= wrap_cdeg(rad) <= 35999
    assert 0 <= wrap_deg(rad) <= 359
    assert 1 <= cdeg_north_36000(rad) <= 36000
    wrapped = wrap_pi(rad)
    assert -math.pi <= wrapped <= math.pi
    # The same direction: the difference is a whole number of turns.
    assert math.isclose(math.cos(wrapped), math.cos(rad), abs_tol=1e-6)
    assert math.isclose(math.sin(wrapped), math.sin(rad), abs_tol=1e-6)


def test_angle_too_large_to_scale_is_unknown() -> None:
    assert wrap_cdeg(1e307) == UINT16_MAX
    assert wrap_deg(-1e308) == 0
    assert cdeg_north_36000(1e307) == 0
    assert -math.pi <= wrap_pi(1e308) <= math.pi


@pytest.mark.parametrize(
    ("rad", "deg"),
    [(0.0, 0), (-0.0001, 0), (math.radians(-1), 359), (math.radians(359.6), 0), (math.pi, 180)],
)
def test_wrap_deg(rad: float, deg: int) -> None:
    assert wrap_deg(rad) == deg


def test_wrap_pi() -> None:
    assert wrap_pi(1.0) == 1.0
    assert wrap_pi(3 * math.pi / 2) == pytest.approx(-math.pi / 2)
    assert wrap_pi(-3 * math.pi / 2) == pytest.approx(math.pi / 2)
    assert wrap_pi(2 * math.pi) == pytest.approx(0.0)


def test_cdeg_north_36000() -> None:
    assert cdeg_north_36000(0.0) == 36000
    assert cdeg_north_36000(2 * math.pi) == 36000
    assert cdeg_north_36000(math.radians(0.01)) == 1
    assert cdeg_north_36000(math.radians(270)) == 27000


def _quaternion_to_euler(w: float, x: float, y: float, z: float) -> tuple[float, float, float]:
    roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))
    yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return roll, pitch, yaw


def test_quaternion_known_values() -> None:
    s = math.sqrt(0.5)
    assert euler_to_quaternion(0, 0, 0) == pytest.approx((1, 0, 0, 0))
    assert euler_to_quaternion(0, 0, math.pi / 2) == pytest.approx((s, 0, 0, s))
    assert euler_to_quaternion(math.pi / 2, 0, 0) == pytest.approx((s, s, 0, 0))
    assert euler_to_quaternion(0, math.pi / 2, 0) == pytest.approx((s, 0, s, 0))


@given(
    st.floats(-math.pi, math.pi),
    st.floats(-1.5, 1.5),  # away from gimbal lock, where roll and yaw are not unique
    st.floats(-math.pi, math.pi),
)
def test_quaternion_round_trip(roll: float, pitch: float, yaw: float) -> None:
    q = euler_to_quaternion(roll, pitch, yaw)
    assert math.fsum(c * c for c in q) == pytest.approx(1.0)
    r, p, y = _quaternion_to_euler(*q)
    assert math.cos(r - roll) == pytest.approx(1.0, abs=1e-9)
    assert p == pytest.approx(pitch, abs=1e-6)
    assert math.cos(y - yaw) == pytest.approx(1.0, abs=1e-9)


def test_quaternion_not_finite() -> None:
    assert all(math.isnan(c) for c in euler_to_quaternion(NAN, 0, 0))
    assert all(math.isnan(c) for c in euler_to_quaternion(0, 0, INF))


# ---------------------------------------------------------------------------------------------
# RateLimiter


def _count(limiter: RateLimiter, times: list[float]) -> int:
    return sum(limiter.ready(t) for t in times)


def test_200hz_decimated_to_10hz_is_10hz() -> None:
    times = [i / 200 for i in range(200 * 60)]  # a minute of 200 Hz frames
    assert _count(RateLimiter(10.0), times) == 600


def test_decimation_with_jitter_keeps_the_rate() -> None:
    rng = random.Random(1)
    times = [i / 200 + rng.uniform(-0.002, 0.002) for i in range(200 * 60)]
    assert _count(RateLimiter(10.0), times) == 600


def test_same_rate_with_jitter_sends_every_call() -> None:
    rng = random.Random(2)
    times = [i / 10 + rng.uniform(-0.005, 0.005) for i in range(600)]
    assert _count(RateLimiter(10.0), times) == 600


def test_a_tick_decimated_to_1hz() -> None:
    rng = random.Random(3)
    times = [i / 10 + rng.uniform(0, 0.02) for i in range(600)]  # a ~100 ms tick for a minute
    assert _count(RateLimiter(1.0), times) == 60


def test_sends_are_spread_evenly() -> None:
    limiter = RateLimiter(10.0)
    sent = [i / 200 for i in range(2000) if limiter.ready(i / 200)]
    gaps = [b - a for a, b in itertools.pairwise(sent)]
    assert min(gaps) == pytest.approx(0.1, abs=0.006)
    assert max(gaps) == pytest.approx(0.1, abs=0.006)


def test_rate_zero_is_off() -> None:
    assert _count(RateLimiter(0.0), [i / 200 for i in range(1000)]) == 0


def test_rate_inf_is_every_call() -> None:
    assert _count(RateLimiter(math.inf), [1.0] * 1000) == 1000


def test_slower_input_than_the_rate_sends_every_call() -> None:
    assert _count(RateLimiter(10.0), [i / 5 for i in range(100)]) == 100


def test_a_gap_restarts_the_schedule_without_a_burst() -> None:
    limiter = RateLimiter(10.0)
    assert _count(limiter, [i / 200 for i in range(200)]) == 10
    # Five seconds of silence, then frames again: one send, not fifty to catch up.
    assert _count(limiter, [6.0 + i / 200 for i in range(20)]) == 1


def test_clock_going_backwards_restarts() -> None:
    limiter = RateLimiter(1.0)
    assert limiter.ready(1000.0)
    assert limiter.ready(5.0)
    assert not limiter.ready(5.1)


def test_restart_and_reset() -> None:
    limiter = RateLimiter(1.0)
    assert limiter.ready(0.0)
    limiter.restart(0.5)
    assert not limiter.ready(0.9)
    assert limiter.ready(1.5)
    limiter.reset()
    assert limiter.ready(1.6)


@pytest.mark.parametrize("rate", [-1.0, NAN])
def test_bad_rate(rate: float) -> None:
    with pytest.raises(ValueError):
        RateLimiter(rate)
