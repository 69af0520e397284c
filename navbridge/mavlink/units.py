"""Small conversions that keep every MAVLink field packable.

pymavlink hands the values to ``struct.pack``, which raises on an integer outside its field's
range, on a float where an integer belongs, and on a finite float beyond FLT_MAX in a float
field. These helpers make each value safe once, in one place:

- Integers are rounded (Python's ``round``: halves to even, irrelevant at these resolutions),
  clamped to the field's range, and NaN/±inf become the field's "unknown" value.
- Floats that are NaN, ±inf or beyond FLT_MAX become NaN: an infinite attitude or speed is not a
  measurement, and NaN is what MAVLink receivers treat as "not known" in float fields. (Clamping
  to FLT_MAX would show a plausible-looking number that nobody measured.)
- Angles are wrapped to the range each field wants: centidegrees 0..35999, whole degrees
  0..359, radians −π..π.

Besides, the attitude conversions: Euler angles to a quaternion, and body rates from one
mounting base's axes to another's.
"""

from __future__ import annotations

import math

FLT_MAX = 3.4028234663852886e38
NAN = math.nan
_INF = math.inf
_PI = math.pi

INT8_MIN, INT8_MAX = -(2**7), 2**7 - 1
INT16_MIN, INT16_MAX = -(2**15), 2**15 - 1
INT32_MIN, INT32_MAX = -(2**31), 2**31 - 1
UINT8_MAX = 2**8 - 1
UINT16_MAX = 2**16 - 1
UINT32_MAX = 2**32 - 1
UINT64_MAX = 2**64 - 1

RAD_TO_CDEG = 18000.0 / math.pi
RAD_TO_DEG = 180.0 / math.pi


def clamp_int(value: float, lo: int, hi: int, unknown: int) -> int:
    """``value`` rounded and clamped to ``lo..hi``; NaN and ±inf give ``unknown``."""
    # One chained comparison rejects NaN (all comparisons false) and both infinities.
    if not -_INF < value < _INF:
        return unknown
    n = round(value)
    if n < lo:
        return lo
    if n > hi:
        return hi
    return n


def f32(value: float) -> float:
    """``value`` if a float32 field can carry it, else NaN (see the module docstring)."""
    if -FLT_MAX <= value <= FLT_MAX:
        return value
    return NAN


def wrap_pi(rad: float) -> float:
    """An angle in radians wrapped to −π..π; NaN when it is not finite."""
    if not -_INF < rad < _INF:
        return NAN
    if -_PI <= rad <= _PI:
        return rad  # the usual case: leave the value bit-for-bit alone
    # sin and cos reduce their argument exactly, which remainder(rad, 2π) cannot do with an
    # inexact 2π: for large angles its error grows with the number of turns.
    return math.atan2(math.sin(rad), math.cos(rad))


def wrap_cdeg(rad: float, unknown: int = UINT16_MAX) -> int:
    """An angle in radians as centidegrees 0..35999 (north 0); ``unknown`` when not finite.

    Rounded before wrapping, so −0.0001 rad (−0.57 cdeg) is 35999 and 2π is 0, never 36000.
    """
    cdeg = rad * RAD_TO_CDEG  # checked after scaling: a huge finite angle overflows to inf
    if not -_INF < cdeg < _INF:
        return unknown
    return round(cdeg) % 36000


def wrap_deg(rad: float, unknown: int = 0) -> int:
    """An angle in radians as whole degrees 0..359 (north 0); ``unknown`` when not finite."""
    deg = rad * RAD_TO_DEG
    if not -_INF < deg < _INF:
        return unknown
    return round(deg) % 360


def cdeg_north_36000(rad: float) -> int:
    """An angle as centidegrees 1..36000, north being 36000, for fields where 0 means "none"
    (GPS_RAW_INT.yaw); 0 when not finite."""
    cdeg = rad * RAD_TO_CDEG
    if not -_INF < cdeg < _INF:
        return 0
    return round(cdeg) % 36000 or 36000


def euler_to_quaternion(roll: float, pitch: float, yaw: float) -> tuple[float, float, float, float]:
    """The quaternion (w, x, y, z) of the ZYX (yaw, pitch, roll) Euler angles, as MAVLink's
    ATTITUDE_QUATERNION wants it; NaN components when an angle is not finite."""
    if not (-math.inf < roll < math.inf and -math.inf < pitch < math.inf):
        return (NAN, NAN, NAN, NAN)
    if not -math.inf < yaw < math.inf:
        return (NAN, NAN, NAN, NAN)
    cr, sr = math.cos(roll * 0.5), math.sin(roll * 0.5)
    cp, sp = math.cos(pitch * 0.5), math.sin(pitch * 0.5)
    cy, sy = math.cos(yaw * 0.5), math.sin(yaw * 0.5)
    return (
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    )


def _dcm(roll: float, pitch: float, yaw: float) -> tuple[tuple[float, float, float], ...]:
    """The rotation matrix (body to NED) of the ZYX Euler angles, row by row."""
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    return (
        (cp * cy, sr * sp * cy - cr * sy, cr * sp * cy + sr * sy),
        (cp * sy, sr * sp * sy + cr * cy, cr * sp * sy - sr * cy),
        (-sp, sr * cp, cr * cp),
    )


def rates_in_base(
    attitude: tuple[float, float, float],
    base: tuple[float, float, float],
    rates: tuple[float, float, float],
) -> tuple[float, float, float]:
    """Body rates (roll, pitch, yaw rate) measured in the frame whose Euler angles are
    ``attitude``, expressed in the frame whose Euler angles (same instant) are ``base``: the
    same angular velocity on the other frame's axes. NaN when an angle is not finite."""
    for angle in (*attitude, *base):
        if not -math.inf < angle < math.inf:
            return (NAN, NAN, NAN)
    a = _dcm(*attitude)
    b = _dcm(*base)
    p, q, r = rates
    # In NED (a times the rates), then onto the other frame's axes (b transposed).
    n = [a[i][0] * p + a[i][1] * q + a[i][2] * r for i in range(3)]
    return (
        b[0][0] * n[0] + b[1][0] * n[1] + b[2][0] * n[2],
        b[0][1] * n[0] + b[1][1] * n[1] + b[2][1] * n[2],
        b[0][2] * n[0] + b[1][2] * n[1] + b[2][2] * n[2],
    )
