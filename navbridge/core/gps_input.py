"""GPS_INPUT: the NAV unit as a GPS for an autopilot (ArduPilot ``GPS1_TYPE = 14``). No I/O.

One message carries one consistent solution: the frame's INS position (lat/lon/alt), its NED
velocity, the receiver's DOPs, fix and satellite count, and the GPS time as a full week and
milliseconds into it (ArduPilot builds its GPS time from ``time_week``/``time_week_ms``, not from
``time_usec``). The frame has no raw GPS position, so the INS one is what an autopilot gets;
its velocity is the INS velocity for the same instant, not the GPS receiver's.

What each field means to ArduPilot (AP_GPS_MAV) and to PX4, and why each is filled so, is
docs/autopilot.md, "GPS_INPUT, field by field". In short:

- fix_type is never 0 (NO_GPS, "no GPS connected"): the message is the GPS speaking. Without a
  position (before the first fix, after a silence or an AHRS re-initialisation: translate.py)
  it is 1 (NO_FIX), as it is after a fix loss, and as ArduPilot itself sets a MAV GPS that
  stops talking. lat/lon are then 0.
- ignore_flags: the accuracies are never reported (the device has none), so SPEED_ACCURACY,
  HORIZONTAL_ACCURACY and VERTICAL_ACCURACY are always set. ALT, VEL_HORIZ and VEL_VERT are set
  while there is no position (the INS altitude and velocity are no measurement until the first
  fix) and, like HDOP and VDOP, for a value that is not finite (or a DOP that is not positive),
  so a broken field is ignored rather than sent as 0. The receiver's DOPs are sent as they are
  without a fix (99.99 from the u-blox): ArduPilot keeps the previous value of an ignored field,
  which after a fix loss would be the last good DOP.
- The GPS time fields are 0 until the GPS clock is trusted (a fix since silence): time_week 0
  is ArduPilot's "no GPS time". There is no ignore flag for them.
- yaw: the dual-antenna heading in cdeg, 0 = not available and 36000 = north, as GPS_RAW_INT.yaw
  (computed by the translator from HDT: core/position.py).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from navbridge.mavlink.dialect import Fields, mavlink
from navbridge.mavlink.gpstime import GpsTime
from navbridge.mavlink.units import UINT8_MAX, clamp_int, f32
from navbridge.nav.frames import NavFrame

if TYPE_CHECKING:
    from navbridge.core.messages import BuildContext

# The rates (Hz). ArduPilot takes a MAVLink GPS for a healthy one only while its messages come
# on average less than 215 ms apart and never two in a row more than 245 ms apart
# (AP_GPS::is_healthy, AP_GPS::update_instance): 5 Hz is its slowest GPS (GPS_MAX_RATE_MS 200)
# and nothing slower is of use to it. 10 Hz is the default: a lost or late message leaves a
# 200 ms gap, not yet "delayed", and a unit at its own default of 10 Hz has every frame sent.
MIN_RATE_HZ = 5.0
DEFAULT_RATE_HZ = 10.0
# GPS_INPUT goes at most with every frame: frames slower than this keep it below ArduPilot's
# 215 ms average, and the translator says so (core/arrivals.py, FrameFloor).
HEALTHY_FRAME_RATE_HZ = 1000.0 / 215.0

NO_FIX = mavlink.GPS_FIX_TYPE_NO_FIX

IGNORE_ALT = mavlink.GPS_INPUT_IGNORE_FLAG_ALT
IGNORE_HDOP = mavlink.GPS_INPUT_IGNORE_FLAG_HDOP
IGNORE_VDOP = mavlink.GPS_INPUT_IGNORE_FLAG_VDOP
IGNORE_VEL_HORIZ = mavlink.GPS_INPUT_IGNORE_FLAG_VEL_HORIZ
IGNORE_VEL_VERT = mavlink.GPS_INPUT_IGNORE_FLAG_VEL_VERT
# The device reports no accuracies: always ignored.
IGNORE_ACCURACIES = (
    mavlink.GPS_INPUT_IGNORE_FLAG_SPEED_ACCURACY
    | mavlink.GPS_INPUT_IGNORE_FLAG_HORIZONTAL_ACCURACY
    | mavlink.GPS_INPUT_IGNORE_FLAG_VERTICAL_ACCURACY
)

_USEC_PER_MS = 1000


def _finite(*values: float) -> bool:
    return all(-math.inf < v < math.inf for v in values)


def gps_input_message(
    frame: NavFrame,
    gps_id: int,
    fix: int,
    lat_e7: int,
    lon_e7: int,
    gps_time: GpsTime | None,
    yaw_cdeg: int,
) -> Fields:
    """GPS_INPUT for ``frame``; ``lat_e7``/``lon_e7`` are 0/0 while there is no position."""
    flags = IGNORE_ACCURACIES
    has_position = lat_e7 != 0 or lon_e7 != 0
    fix = max(fix, NO_FIX) if has_position else NO_FIX
    if not has_position:
        flags |= IGNORE_ALT | IGNORE_VEL_HORIZ | IGNORE_VEL_VERT
    if not _finite(frame.alt):
        flags |= IGNORE_ALT
    if not frame.hdop > 0.0 or not _finite(frame.hdop):
        flags |= IGNORE_HDOP
    if not frame.vdop > 0.0 or not _finite(frame.vdop):
        flags |= IGNORE_VDOP
    if not _finite(frame.velocity_n, frame.velocity_e):
        flags |= IGNORE_VEL_HORIZ
    if not _finite(frame.velocity_d):
        flags |= IGNORE_VEL_VERT
    if gps_time is not None:
        time_usec = gps_time.unix_usec
        week = gps_time.week
        week_ms = gps_time.tow_usec // _USEC_PER_MS
    else:
        time_usec = week = week_ms = 0  # ArduPilot then has no GPS time from us
    return mavlink.MAVLink_gps_input_message, (
        time_usec,
        gps_id,
        flags,
        week_ms,
        week,
        fix,
        lat_e7,
        lon_e7,
        f32(frame.alt) if not flags & IGNORE_ALT else 0.0,
        f32(frame.hdop) if not flags & IGNORE_HDOP else 0.0,
        f32(frame.vdop) if not flags & IGNORE_VDOP else 0.0,
        f32(frame.velocity_n) if not flags & IGNORE_VEL_HORIZ else 0.0,
        f32(frame.velocity_e) if not flags & IGNORE_VEL_HORIZ else 0.0,
        f32(frame.velocity_d) if not flags & IGNORE_VEL_VERT else 0.0,
        0.0,  # speed_accuracy: not reported (ignored)
        0.0,  # horiz_accuracy: not reported (ignored)
        0.0,  # vert_accuracy: not reported (ignored)
        clamp_int(frame.satellite_num, 0, UINT8_MAX, 0),
        yaw_cdeg,
    )


def gps_input(frame: NavFrame, s: BuildContext) -> Fields:
    """The stream table's builder (core/messages.py): GPS_INPUT as of the frame."""
    yaw, _ = s.gps_heading(frame)
    return gps_input_message(frame, s.gps_id, s.fix, s.lat_e7, s.lon_e7, s.gps_time(frame), yaw)
