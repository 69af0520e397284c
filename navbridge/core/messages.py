"""The builders of the streamed messages: one function per message of the stream table
(``streams.py``), as docs/mavlink-mapping.md maps each field. No I/O, no clock.

A builder takes the latest frame (None for a periodic message before the first frame) and the
translator's view of it (:class:`BuildContext`: the time, the position as reported, home, the fix)
and returns the message, or None when there is nothing to put in it. Every value is made
packable with the helpers of ``mavlink/units.py``.

Per frame (position, home and the GPS time are the translator's: translate.py):

- ATTITUDE: roll, pitch, rates as given; yaw wrapped to −π..π.
- GLOBAL_POSITION_INT: lat/lon degE7 (0/0 while there is no position), alt mm,
  relative_alt mm above home (0 until home exists), vx/vy/vz cm/s (0 when not finite), hdg cdeg
  0..35999 from yaw (65535 when not finite).
- VFR_HUD: groundspeed hypot(vn, ve), heading whole degrees 0..359 from yaw (0 when not finite:
  the field has no "unknown"), alt m, climb −velocity_d, airspeed 0 and throttle 0 (the device's
  velocity_air is marked invalid by the vendor).
- GPS_RAW_INT: when the GPS part of the frame changes (alt_gps, GPS_vn/ve/vd, yaw_gps,
  satellite_num, hdop, vdop, gps_status, HDT, the GPS clock fields), at most at
  ``rates.gps_raw_int``, and at least once a second (or at the configured rate, if that is
  lower) even when nothing changes; 0 turns it off. fix_type ← gps_status (values above 6 are
  undocumented and sent as 0, no GPS); eph/epv ← hdop/vdop × 100 (65535 unknown); vel ←
  hypot(GPS_vn, GPS_ve) cm/s (65534 at most, 65535 unknown); cog ← yaw_gps cdeg 0..35999;
  satellites_visible (255 unknown); alt ← alt_gps mm; time_usec ← the GPS time as UTC UNIX µs
  when known, else 0. Extension yaw ← HDT in cdeg, 36000 meaning north and 0 meaning no
  dual-antenna heading: none without a 3D fix, and HDT ≤ 0 or above 360° is "no heading" unless
  ``device.dual_antenna``, with which HDT = 0 is north. hdg_acc ← HDG_Dev (degE5) while that
  heading is valid.
- ALTITUDE: altitude_monotonic ← alt_baro, altitude_amsl ← alt, altitude_relative ← alt above
  home (NaN until home), altitude_local/terrain and bottom_clearance NaN (not measured; NaN is
  what PX4 sends for them). time_usec is the bridge's boot time in µs, like time_boot_ms.
- ATTITUDE_QUATERNION: the ZYX (yaw-pitch-roll) quaternion of the Euler angles.
- SCALED_PRESSURE: temperature cdegC ← temperature; press_abs and press_diff NaN, since the
  device reports no pressure (0 hPa would read as a vacuum); temperature_press_diff 0 ("not
  available" by the message's definition).
- AHRS2: the attitude of the mounting base ``device.attitude_base`` did not choose (below), at
  the position and altitude of GLOBAL_POSITION_INT; only for frames with a second attitude.
- GPS_INPUT (``gps_input.py``), only with ``mavlink.gps_input.enabled``, at its rate.
"""

from __future__ import annotations

import math
from operator import attrgetter
from typing import TYPE_CHECKING, Protocol

from navbridge.mavlink.dialect import Fields
from navbridge.mavlink.dialect import mavlink as _ml
from navbridge.mavlink.identity import MAVLINK_VERSION
from navbridge.mavlink.units import (
    FLT_MAX,
    INT16_MAX,
    INT16_MIN,
    INT32_MAX,
    INT32_MIN,
    NAN,
    RAD_TO_CDEG,
    RAD_TO_DEG,
    UINT8_MAX,
    UINT16_MAX,
    UINT64_MAX,
    clamp_int,
    euler_to_quaternion,
    f32,
    wrap_cdeg,
    wrap_deg,
    wrap_pi,
)

_INF = math.inf
_PI = math.pi

if TYPE_CHECKING:
    from navbridge.mavlink.gpstime import GpsTime
    from navbridge.mavlink.identity import Identity
    from navbridge.nav.decoder import DecoderStats
    from navbridge.nav.frames import NavFrame

_Attitude = _ml.MAVLink_attitude_message
_GlobalPositionInt = _ml.MAVLink_global_position_int_message
_VfrHud = _ml.MAVLink_vfr_hud_message
_GpsRawInt = _ml.MAVLink_gps_raw_int_message
_Altitude = _ml.MAVLink_altitude_message
_AttitudeQuaternion = _ml.MAVLink_attitude_quaternion_message
_Ahrs2 = _ml.MAVLink_ahrs2_message
_ScaledPressure = _ml.MAVLink_scaled_pressure_message
_SysStatus = _ml.MAVLink_sys_status_message
_SystemTime = _ml.MAVLink_system_time_message
_Heartbeat = _ml.MAVLink_heartbeat_message

SENSORS_PRESENT = (
    _ml.MAV_SYS_STATUS_SENSOR_3D_GYRO
    | _ml.MAV_SYS_STATUS_SENSOR_3D_ACCEL
    | _ml.MAV_SYS_STATUS_SENSOR_3D_MAG
    | _ml.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
    | _ml.MAV_SYS_STATUS_SENSOR_GPS
    | _ml.MAV_SYS_STATUS_AHRS
)
# Healthy, though neither present nor enabled: there is no fence, so it is not breached. A
# clear bit reads as a breach (MAVProxy says "fence breach"); ArduPilot sets it the same way.
_GEOFENCE_NOT_BREACHED = _ml.MAV_SYS_STATUS_GEOFENCE


class BuildContext(Protocol):
    """What the builders read of the translator, as of the frame or tick being answered."""

    identity: Identity
    gps_id: int  # GPS_INPUT.gps_id
    boot_ms: int  # time_boot_ms of now
    lat_e7: int  # the position as reported: 0/0 while there is none
    lon_e7: int
    stats: DecoderStats  # the decoder's counters, as of the latest tick or request
    home_alt: float | None  # None until home is set

    # Read-only: the translator keeps it behind a property.
    @property
    def fix(self) -> int: ...  # gps_status, undocumented values as 0

    def boot_usec(self) -> int: ...
    def gps_time(self, frame: NavFrame) -> GpsTime | None: ...
    def gps_heading(self, frame: NavFrame) -> tuple[int, int]: ...
    def unix_usec(self) -> int: ...
    def system_status(self) -> int: ...
    def sensor_health(self) -> int: ...
    def drop_rate(self) -> int: ...


# -- per frame ----------------------------------------------------------------------------------


# The three messages of every frame spell out the usual case of units.py's conversions (a value
# in range, passed on or rounded) and call the helper only for the rest: the same values, without
# a call per field (docs/performance.md has what that saves).


def attitude(frame: NavFrame, s: BuildContext) -> Fields:
    roll = frame.roll
    pitch = frame.pitch
    yaw = frame.yaw
    roll_rate = frame.roll_rate
    pitch_rate = frame.pitch_rate
    yaw_rate = frame.yaw_rate
    return _Attitude, (
        s.boot_ms,
        roll if -FLT_MAX <= roll <= FLT_MAX else NAN,
        pitch if -FLT_MAX <= pitch <= FLT_MAX else NAN,
        yaw if -_PI <= yaw <= _PI else wrap_pi(yaw),
        roll_rate if -FLT_MAX <= roll_rate <= FLT_MAX else NAN,
        pitch_rate if -FLT_MAX <= pitch_rate <= FLT_MAX else NAN,
        yaw_rate if -FLT_MAX <= yaw_rate <= FLT_MAX else NAN,
    )


def global_position_int(frame: NavFrame, s: BuildContext) -> Fields:
    alt = frame.alt * 1000.0
    home = s.home_alt
    relative = 0
    if home is not None:
        above = (frame.alt - home) * 1000.0
        relative = (
            round(above)
            if INT32_MIN <= above <= INT32_MAX
            else clamp_int(above, INT32_MIN, INT32_MAX, 0)
        )
    vx = frame.velocity_n * 100.0
    vy = frame.velocity_e * 100.0
    vz = frame.velocity_d * 100.0
    hdg = frame.yaw * RAD_TO_CDEG
    return _GlobalPositionInt, (
        s.boot_ms,
        s.lat_e7,
        s.lon_e7,
        round(alt) if INT32_MIN <= alt <= INT32_MAX else clamp_int(alt, INT32_MIN, INT32_MAX, 0),
        relative,
        round(vx) if INT16_MIN <= vx <= INT16_MAX else clamp_int(vx, INT16_MIN, INT16_MAX, 0),
        round(vy) if INT16_MIN <= vy <= INT16_MAX else clamp_int(vy, INT16_MIN, INT16_MAX, 0),
        round(vz) if INT16_MIN <= vz <= INT16_MAX else clamp_int(vz, INT16_MIN, INT16_MAX, 0),
        round(hdg) % 36000 if -_INF < hdg < _INF else wrap_cdeg(frame.yaw),
    )


def vfr_hud(frame: NavFrame, s: BuildContext) -> Fields:
    groundspeed = math.hypot(frame.velocity_n, frame.velocity_e)
    heading = frame.yaw * RAD_TO_DEG
    alt = frame.alt
    climb = -frame.velocity_d
    return _VfrHud, (
        0.0,  # airspeed: the device's velocity_air is marked invalid by the vendor
        groundspeed if groundspeed <= FLT_MAX else NAN,  # never negative
        round(heading) % 360 if -_INF < heading < _INF else wrap_deg(frame.yaw),
        0,  # throttle
        alt if -FLT_MAX <= alt <= FLT_MAX else NAN,
        climb if -FLT_MAX <= climb <= FLT_MAX else NAN,
    )


def gps_raw_int(frame: NavFrame, s: BuildContext) -> Fields:
    t = s.gps_time(frame)
    time_usec = t.unix_usec if t is not None and 0 <= t.unix_usec <= UINT64_MAX else 0
    yaw, hdg_acc = s.gps_heading(frame)
    return _GpsRawInt, (
        time_usec,
        s.fix,
        s.lat_e7,
        s.lon_e7,
        clamp_int(frame.alt_gps * 1000.0, INT32_MIN, INT32_MAX, 0),
        clamp_int(frame.hdop * 100.0, 0, UINT16_MAX, UINT16_MAX),
        clamp_int(frame.vdop * 100.0, 0, UINT16_MAX, UINT16_MAX),
        clamp_int(math.hypot(frame.GPS_vn, frame.GPS_ve) * 100.0, 0, UINT16_MAX - 1, UINT16_MAX),
        wrap_cdeg(frame.yaw_gps),
        clamp_int(frame.satellite_num, 0, UINT8_MAX, UINT8_MAX),
        0,  # alt_ellipsoid: not reported
        0,  # h_acc
        0,  # v_acc
        0,  # vel_acc
        hdg_acc,
        yaw,
    )


# Everything GPS_RAW_INT reports that comes from the receiver: a change in any is news.
gps_part = attrgetter(
    "alt_gps",
    "GPS_vn",
    "GPS_ve",
    "GPS_vd",
    "yaw_gps",
    "satellite_num",
    "hdop",
    "vdop",
    "gps_status",
    "HDT",
    "gps_hh",
    "gps_mm",
    "gps_ss",
    "gps_ms",
    "gps_day",
    "gps_week",
)


def altitude(frame: NavFrame, s: BuildContext) -> Fields:
    alt = frame.alt
    home = s.home_alt
    rel = alt - home if home is not None else NAN
    return _Altitude, (s.boot_usec(), f32(frame.alt_baro), f32(alt), NAN, f32(rel), NAN, NAN)


def attitude_quaternion(frame: NavFrame, s: BuildContext) -> Fields:
    q = euler_to_quaternion(frame.roll, frame.pitch, frame.yaw)
    # repr_offset_q stays 0: QGroundControl would show the attitude turned by it.
    return _AttitudeQuaternion, (
        s.boot_ms,
        *q,
        f32(frame.roll_rate),
        f32(frame.pitch_rate),
        f32(frame.yaw_rate),
    )


def has_second_attitude(frame: NavFrame) -> bool:
    return frame.roll2 is not None


def ahrs2(frame: NavFrame, s: BuildContext) -> Fields | None:
    """The other base's attitude (roll2..yaw2 as the translator sees the frame) at the INS
    position and altitude; None while the frames carry one attitude."""
    roll2, pitch2, yaw2 = frame.roll2, frame.pitch2, frame.yaw2
    if roll2 is None or pitch2 is None or yaw2 is None:
        return None
    return _Ahrs2, (f32(roll2), f32(pitch2), wrap_pi(yaw2), f32(frame.alt), s.lat_e7, s.lon_e7)


def scaled_pressure(frame: NavFrame, s: BuildContext) -> Fields:
    # No pressure reported: NaN, since 0 hPa would read as a vacuum.
    temperature = clamp_int(frame.temperature * 100, INT16_MIN, INT16_MAX, 0)
    return _ScaledPressure, (s.boot_ms, NAN, NAN, temperature, 0)


# -- periodic -----------------------------------------------------------------------------------


def heartbeat(frame: NavFrame | None, s: BuildContext) -> Fields:
    identity = s.identity
    # No modes: base_mode 0, custom_mode 0.
    return _Heartbeat, (
        identity.mav_type,
        identity.autopilot,
        0,
        0,
        s.system_status(),
        MAVLINK_VERSION,
    )


def sys_status(frame: NavFrame | None, s: BuildContext) -> Fields:
    present = SENSORS_PRESENT if frame is not None else 0
    stats = s.stats
    return _SysStatus, (
        present,
        present,
        s.sensor_health() & present | _GEOFENCE_NOT_BREACHED,
        0,  # load: not measured
        UINT16_MAX,  # voltage_battery: not sent
        -1,  # current_battery: not sent
        -1,  # battery_remaining: not sent
        s.drop_rate(),
        min(stats.frames_dropped, UINT16_MAX),
        min(stats.bad_checksum, UINT16_MAX),
        min(stats.bad_length, UINT16_MAX),
        min(stats.unknown_id, UINT16_MAX),
        min(stats.odd_length, UINT16_MAX),
    )


def system_time(frame: NavFrame | None, s: BuildContext) -> Fields:
    return _SystemTime, (s.unix_usec(), s.boot_ms)
