"""NAV frames to MAVLink messages, as mavlink-mapping.md specifies; no I/O, no clock.

The caller passes every time in: ``now`` (monotonic seconds) and ``unix_now`` (the host's UTC
wall clock, used only to resolve the 10-bit GPS week). ``on_frame`` answers each NavFrame with the
messages it causes; ``tick`` answers with the periodic ones and with what the passage of time
reveals (silence), and ``next_due`` says when ``tick`` next has something to do, so that the
daemon sleeps until then instead of ticking at a fixed rate. Every message returned packs: see
``units.py`` for how values are kept within their fields (integers rounded, clamped, NaN/±inf
to the field's "unknown"; floats that are not finite become NaN).

Per frame, each at most at its configured rate (``RatesConfig``; ``inf`` = every frame):

- ATTITUDE: roll, pitch, rates as given; yaw wrapped to −π..π.
- GLOBAL_POSITION_INT: lat/lon degE7 (0/0 while there is no position, below), alt mm,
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
  dual-antenna heading: HDT ≤ 0 or above 360° is "no heading" unless ``device.dual_antenna``,
  with which HDT = 0 is north. hdg_acc ← HDG_Dev (degE5) while that heading is valid.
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

Mounting bases: 134-byte frames carry a second ("vertical mode") attitude, roll2/pitch2/yaw2.
With ``device.attitude_base = "vertical"`` each such frame is first seen from that base: its two
attitudes change places and the body rates are turned onto the vertical base's axes, so every
message made from roll/pitch/yaw (ATTITUDE, ATTITUDE_QUATERNION, VFR_HUD heading,
GLOBAL_POSITION_INT hdg) reports the vertical base and AHRS2 the primary. A frame without one is
reported in the primary base; a STATUSTEXT says so when that starts and when it ends.
ATTITUDE_QUATERNION.repr_offset_q is always 0 (no display rotation): QGroundControl would show
the attitude turned by it, not the base chosen.

Rates change at run time (``set_rate``, from stream control and parameters: streams.py,
params.py); ``configured_rate`` is what "default" restores. ``message`` builds any of these
messages on request (MAV_CMD_REQUEST_MESSAGE) from the latest frame, outside the schedules.

Position: the INS lat/lon are not a position until the device has reported a 2D or better fix
(gps_status ≥ 2) since the translator started, since the device came back from silence, or
since its AHRS re-initialised; until then GLOBAL_POSITION_INT and GPS_RAW_INT carry lat = lon =
0. A latitude outside ±90° or longitude outside ±180° is no position either. Home is the INS
position (lat, lon, alt) of the first frame with a 3D fix (gps_status ≥ 3) and a position; it is
kept through silences (the vehicle's home does not move when a cable is unplugged), so it is set
once a run. As the vehicle, HOME_POSITION goes out when it is set (lat/lon/alt of home, x/y/z 0,
q = [1, 0, 0, 0], time_usec the bridge's boot time in µs); ``home_position`` builds it on request
(streams.py), also beside an autopilot, where announcing it unasked is the autopilot's job.

GPS time (``gpstime.py``): the clock fields are trusted once the device has reported a fix
since the translator started or came back from silence; before that a receiver's clock fields
are unspecified (typically zeros, which would resolve to a confident but wrong date).

Periodic, from ``tick`` at their configured rates (default 1 Hz), each at its slot and never
before it (whatever else a tick came for); at most one per PERIODIC_MIN_INTERVAL, so "every
frame" or a rate above 20 Hz means 20 Hz (they are not tied to frames, and a wake-up per
millisecond for a HEARTBEAT helps no ground station):

- HEARTBEAT (``identity.py``): system_status BOOT while the AHRS initialises (state 0), ACTIVE
  when normal (1), CRITICAL when in error (2 or an undocumented 3..7), when the device is silent,
  the serial port is lost, or no frame has been seen yet.
- SYS_STATUS: nothing present until a frame has been seen; then 3D_GYRO, 3D_ACCEL, 3D_MAG,
  ABSOLUTE_PRESSURE, GPS and AHRS present and enabled. Healthy: each sensor unless its fault bit
  is set (the magnetometer also while it needs calibration); GPS with a 3D fix or better (a 2D
  fix is not a healthy GPS for a vehicle); AHRS when its state is normal. While the device is
  silent or the port is lost none of these is healthy. GEOFENCE is never present but always
  healthy: there is no fence, so no breach (a clear bit is a breach to MAVProxy). Battery: "not
  sent" (voltage UINT16_MAX, current −1, remaining −1). errors_comm = frames dropped since start
  (clamped to UINT16_MAX), drop_rate_comm = dropped / (decoded + dropped) since the previous
  SYS_STATUS in 0.01 % units; errors_count1..4 = bad checksums, bad lengths, unknown ids, odd
  lengths (the decoder's own counters; the fields are autopilot-specific).
- SYSTEM_TIME: the last resolved GPS time (UTC) advanced by the monotonic time since the frame
  whose clock fields changed to it, else 0.

STATUSTEXT, only when something changes, never per frame: compass calibration needed/done, each
sensor fault appearing/clearing, a redundancy switch, GPS fix lost/regained, the AHRS entering or
leaving error (and its re-initialisation), the device going silent/resuming, the serial port
lost/regained. Problems already present in the first frame are announced once; the first
frame's redundancy selection and fix state are the baseline and not announced. What a frame
reveals (including "receiving device data" after a silence) comes back from ``on_frame``, what
the passage of time or the port reveals from ``tick``. While the port is lost, the device's
silence is not announced separately; after the port reopens the device has
``device.silent_timeout`` to start talking before it is. A port that has not opened yet (the
daemon's first tick comes before the port opens) is awaited, not lost: its opening is the first
news.

``state()`` is the device's state (core/state.py) that every reader of it shares: MAVLink's
silence and MQTT's, the metrics' frame rate and STATUS='s are the same values.
"""

from __future__ import annotations

import math
from dataclasses import fields
from operator import attrgetter
from typing import Any

from navbridge.config import HEARTBEAT_MIN_HZ, DeviceConfig, MavlinkConfig
from navbridge.core.output import Output
from navbridge.core.state import DeviceState
from navbridge.mavlink.dialect import MAVLinkMessage, constructor
from navbridge.mavlink.dialect import mavlink as _ml
from navbridge.mavlink.gps_input import gps_input_message
from navbridge.mavlink.gpstime import nav_gps_time
from navbridge.mavlink.identity import Identity
from navbridge.mavlink.rates import RateLimiter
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
    UINT32_MAX,
    UINT64_MAX,
    cdeg_north_36000,
    clamp_int,
    euler_to_quaternion,
    f32,
    rates_in_base,
    wrap_cdeg,
    wrap_deg,
    wrap_pi,
)
from navbridge.nav.decoder import DecoderStats
from navbridge.nav.frames import (
    STATE_ACCEL_FAULT,
    STATE_AHRS_MASK,
    STATE_BARO_FAULT,
    STATE_COMPASS_FAULT,
    STATE_COMPASS_NEEDS_CAL,
    STATE_GYRO_FAULT,
    AhrsState,
    GpsStatus,
    NavFrame,
)

# Each made as its class would make it, minus pymavlink's two-level __init__ (dialect.py).
_Attitude = constructor(_ml.MAVLink_attitude_message)
_GlobalPositionInt = constructor(_ml.MAVLink_global_position_int_message)
_VfrHud = constructor(_ml.MAVLink_vfr_hud_message)
_GpsRawInt = constructor(_ml.MAVLink_gps_raw_int_message)
_Altitude = constructor(_ml.MAVLink_altitude_message)
_AttitudeQuaternion = constructor(_ml.MAVLink_attitude_quaternion_message)
_Ahrs2 = constructor(_ml.MAVLink_ahrs2_message)
_ScaledPressure = constructor(_ml.MAVLink_scaled_pressure_message)
_SysStatus = constructor(_ml.MAVLink_sys_status_message)
_SystemTime = constructor(_ml.MAVLink_system_time_message)
_HomePosition = _ml.MAVLink_home_position_message
_Statustext = _ml.MAVLink_statustext_message

SEVERITY_CRITICAL = _ml.MAV_SEVERITY_CRITICAL
SEVERITY_WARNING = _ml.MAV_SEVERITY_WARNING
SEVERITY_NOTICE = _ml.MAV_SEVERITY_NOTICE
SEVERITY_INFO = _ml.MAV_SEVERITY_INFO

STATUSTEXT_MAX = 50  # STATUSTEXT.text is char[50]

_SENSOR_GYRO = _ml.MAV_SYS_STATUS_SENSOR_3D_GYRO
_SENSOR_ACCEL = _ml.MAV_SYS_STATUS_SENSOR_3D_ACCEL
_SENSOR_MAG = _ml.MAV_SYS_STATUS_SENSOR_3D_MAG
_SENSOR_BARO = _ml.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
_SENSOR_GPS = _ml.MAV_SYS_STATUS_SENSOR_GPS
_SENSOR_AHRS = _ml.MAV_SYS_STATUS_AHRS
SENSORS_PRESENT = (
    _SENSOR_GYRO | _SENSOR_ACCEL | _SENSOR_MAG | _SENSOR_BARO | _SENSOR_GPS | _SENSOR_AHRS
)
# Healthy, though neither present nor enabled: there is no fence, so it is not breached. A
# clear bit reads as a breach (MAVProxy says "fence breach"); ArduPilot sets it the same way.
_GEOFENCE_NOT_BREACHED = _ml.MAV_SYS_STATUS_GEOFENCE

# The gps_status a frame must report for a position (2D) and for home and GPS health (3D).
# Plain ints: every frame compares with them, and int with int is Python's quickest comparison.
FIX_FOR_POSITION = int(GpsStatus.FIX_2D)
FIX_FOR_HOME = int(GpsStatus.FIX_3D)
_MAX_FIX = int(GpsStatus.RTK_FIXED)

# The attribute holding each rate's limiter (read on the hot path without a dict lookup).
_LIMITER_ATTRS = {
    "attitude": "_attitude",
    "global_position_int": "_global_position",
    "vfr_hud": "_vfr_hud",
    "gps_raw_int": "_gps_raw",
    "altitude": "_altitude",
    "attitude_quaternion": "_quaternion",
    "ahrs2": "_ahrs2",
    "scaled_pressure": "_pressure",
    "heartbeat": "_heartbeat",
    "sys_status": "_sys_status",
    "system_time": "_system_time",
    "gps_input": "_gps_input",
}

# device.attitude_base: which mounting base ATTITUDE and all made from roll/pitch/yaw report.
ATTITUDE_BASE_PRIMARY = "primary"
ATTITUDE_BASE_VERTICAL = "vertical"
ATTITUDE_BASES = (ATTITUDE_BASE_PRIMARY, ATTITUDE_BASE_VERTICAL)
TEXT_NO_VERTICAL = "NAV: no vertical attitude; ATTITUDE is primary"
TEXT_VERTICAL = "NAV: ATTITUDE is the vertical base"

# "At least once a second" for GPS_RAW_INT, whatever changes.
GPS_RAW_MIN_RATE = 1.0

# Faster than any device sends frames, so the same as with every frame. A rate is also a
# PARAM_VALUE (float32): SET_MESSAGE_INTERVAL of 1e-37 µs must not become 1e43 Hz, which
# no parameter could report.
MAX_RATE_HZ = 1000.0


def _every_frame_above_max(hz: float) -> float:
    return math.inf if hz > MAX_RATE_HZ else hz


# The frame rate of ``state()``: the frames after the one that opened a window of at least
# RATE_WINDOW, over the time from that frame to the one that closes it. Counting the frames
# between two moments instead counts N or N ± 1 by where the moments fall among the frames (a
# 10 Hz stream read 9 or 11 Hz). With no frame for RATE_IDLE (ticks tell) the rate is 0.
RATE_WINDOW = 1.0
RATE_IDLE = 2.0

# The periodic messages' shortest interval: "every frame" (inf) or a rate above 20 Hz gives one
# per 50 ms (not a wake-up per ms).
PERIODIC_MIN_INTERVAL = 0.05
# A tick this close before a slot takes it: float rounding of a time computed one way and a
# slot computed another must not push a message to the next tick.
SLOT_EARLY = 1e-3

_FAULTS = (
    (STATE_COMPASS_FAULT, "compass"),
    (STATE_GYRO_FAULT, "gyro"),
    (STATE_ACCEL_FAULT, "accelerometer"),
    (STATE_BARO_FAULT, "barometer"),
)

# redundancy byte: (shift, sensor, names of the sources by value)
_IMU_SOURCES = ("external", "internal #1", "internal #2")
_REDUNDANCY = (
    (0, "accelerometer", _IMU_SOURCES),
    (2, "gyro", _IMU_SOURCES),
    (4, "compass", ("external", "internal")),
    (6, "GPS", ("internal", "external")),
)

_FIX_NAMES = {2: "2D", 3: "3D", 4: "DGPS", 5: "RTK float", 6: "RTK fixed"}

# Everything GPS_RAW_INT reports that comes from the receiver: a change in any is news.
_gps_part = attrgetter(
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

# A frame's values in field order, and where the attitude goes among them: a frame seen from the
# vertical base is built from them at half the cost of dataclasses.replace.
_FRAME_FIELDS = tuple(f.name for f in fields(NavFrame))
_frame_values = attrgetter(*_FRAME_FIELDS)
_ATTITUDE_SLOTS = tuple(
    _FRAME_FIELDS.index(name)
    for name in (
        "roll",
        "pitch",
        "yaw",
        "roll_rate",
        "pitch_rate",
        "yaw_rate",
        "roll2",
        "pitch2",
        "yaw2",
    )
)

_DEG_E5_PER_RAD = RAD_TO_DEG * 1e5
_PI = math.pi
_INF = math.inf
_hypot = math.hypot
# Field bounds as floats: a float compares with a float at once, with an int the long way.
_INT16_LO, _INT16_HI = float(INT16_MIN), float(INT16_MAX)
_INT32_LO, _INT32_HI = float(INT32_MIN), float(INT32_MAX)
_FULL_CIRCLE = 2.0 * math.pi


def _ahrs_class(state: int) -> int:
    """The AHRS state bits, undocumented values (3..7) counting as an error."""
    ahrs = state & STATE_AHRS_MASK
    return ahrs if ahrs <= AhrsState.NORMAL else AhrsState.ERROR


class Translator:
    """NavFrames in, MAVLink messages out; see the module docstring for the mapping."""

    def __init__(self, mavlink: MavlinkConfig, device: DeviceConfig, boot_time: float) -> None:
        self.identity = Identity.from_config(mavlink)
        self._boot = boot_time
        self._dual_antenna = device.dual_antenna
        self._silent_timeout = device.silent_timeout
        self._vertical = device.attitude_base == ATTITUDE_BASE_VERTICAL
        # Whether the latest frame lacked the vertical attitude that was asked for (None: no
        # frame since the base was chosen), so that only a change is announced.
        self._base_missing: bool | None = None

        # One limiter per rate name (RatesConfig's fields), replaced whole by ``set_rate``.
        self._configured: dict[str, float] = {
            name: _every_frame_above_max(hz) for name, hz in mavlink.rates.model_dump().items()
        }
        gps_input = mavlink.gps_input
        self._gps_id = gps_input.gps_id
        self._configured["gps_input"] = gps_input.rate if gps_input.enabled else 0.0
        self._limiters: dict[str, RateLimiter] = {}
        for name, hz in self._configured.items():
            self.set_rate(name, hz)

        # The latest frame and what has been concluded from the frames so far.
        self._frame: NavFrame | None = None
        self._frames_seen = 0
        self._last_frame_at: float | None = None
        self._fix = 0  # gps_status of the latest frame, undocumented values as 0
        self._state: int | None = None  # state byte of the previous frame
        self._redundancy: int | None = None
        self._has_fix: bool | None = None
        self._position_valid = False
        self._gps_trusted = False  # the clock fields mean something (see the docstring)
        self._home_alt: float | None = None
        self._home: tuple[int, int, int] | None = None  # lat, lon degE7 and alt mm of home
        self._gps_sent: tuple[Any, ...] | None = None  # the GPS part last sent in GPS_RAW_INT
        self._lat_e7 = self._lon_e7 = 0  # the position last sent (0/0: none)

        # GPS time: the frame whose clock fields last changed, resolved lazily at 1 Hz.
        self._time_ms: int | None = None
        self._time_ss: int | None = None
        self._time_pending: tuple[NavFrame, float, float] | None = None  # frame, now, unix_now
        self._time_anchor: tuple[int, float] | None = None  # (UNIX µs, monotonic s)

        # Link state.
        self._now = boot_time  # the latest time we were given, for ``summary``
        self._connected = True
        # Whether the port has been seen open: one that never was cannot be lost, only awaited.
        self._port_opened = False
        self._silent = False
        self._silence_reported = False
        self._silence_ref = boot_time  # silence is counted from here or the last frame
        self._tick_at = boot_time  # the latest tick
        # No periodic message before this: PERIODIC_MIN_INTERVAL after the latest one.
        self._periodic_floor = -math.inf

        # Frame rate over RATE_WINDOW, and the decoder counters at the previous SYS_STATUS.
        self._window_start: float | None = None  # the frame that opened the window
        self._window_frames = 0  # frames since then
        self._frame_rate = 0.0
        self._prev_decoded = 0
        self._prev_dropped = 0

    # -----------------------------------------------------------------------------------------
    # Rates, changed live by the ground station (streams.py, params.py)

    @property
    def rate_names(self) -> tuple[str, ...]:
        return tuple(self._configured)

    def rate(self, name: str) -> float:
        """The current rate of ``name`` (a RatesConfig field or "gps_input") in Hz."""
        return self._limiters[name].rate_hz

    def configured_rate(self, name: str) -> float:
        """The rate the configuration gave ``name``: what "default" restores."""
        return self._configured[name]

    def set_rate(self, name: str, hz: float) -> None:
        """Change a message's rate from now on; raises KeyError/ValueError for a bad one,
        HEARTBEAT below HEARTBEAT_MIN_HZ included (callers refuse that before they get here)."""
        if name not in self._configured:
            raise KeyError(name)
        if name == "heartbeat" and not hz >= HEARTBEAT_MIN_HZ:
            raise ValueError(f"HEARTBEAT at {hz} Hz: it is never below {HEARTBEAT_MIN_HZ} Hz")
        hz = _every_frame_above_max(hz)
        limiter = RateLimiter(hz)
        self._limiters[name] = limiter
        setattr(self, _LIMITER_ATTRS[name], limiter)
        if name == "gps_raw_int":
            self._gps_keepalive = RateLimiter(min(GPS_RAW_MIN_RATE, hz) if hz else 0.0)

    @property
    def dual_antenna(self) -> bool:
        return self._dual_antenna

    @dual_antenna.setter
    def dual_antenna(self, value: bool) -> None:
        self._dual_antenna = bool(value)

    @property
    def attitude_base(self) -> str:
        """The base asked for: "primary" or "vertical" (see the module docstring)."""
        return ATTITUDE_BASE_VERTICAL if self._vertical else ATTITUDE_BASE_PRIMARY

    @attitude_base.setter
    def attitude_base(self, base: str) -> None:
        if base not in ATTITUDE_BASES:
            raise ValueError(f"attitude base {base!r} is not one of {', '.join(ATTITUDE_BASES)}")
        self._vertical = base == ATTITUDE_BASE_VERTICAL
        self._base_missing = None  # a fallback is announced afresh under the new choice

    @property
    def silent_timeout(self) -> float:
        return self._silent_timeout

    @silent_timeout.setter
    def silent_timeout(self, seconds: float) -> None:
        if not 0.0 < seconds < math.inf:
            raise ValueError(f"silent timeout {seconds} is not > 0")
        self._silent_timeout = seconds

    @property
    def frame_rate(self) -> float:
        """Frames per second over the latest RATE_WINDOW."""
        return self._frame_rate

    # -----------------------------------------------------------------------------------------
    # Per frame

    def on_frame(self, frame: NavFrame, now: float, unix_now: float) -> list[MAVLinkMessage]:
        """The messages ``frame``, received at ``now``, causes."""
        out: list[MAVLinkMessage] = []
        if self._vertical:
            frame = self._in_vertical_base(frame, out)
        self._now = now
        self._frame = frame
        self._frames_seen += 1
        self._last_frame_at = now
        self._count_frame(now)
        if self._silent:
            self._resume(out)

        fix = frame.gps_status
        if not 0 <= fix <= _MAX_FIX:
            fix = 0
        self._fix = fix
        if frame.state != self._state:
            self._on_state_change(frame.state, out)
        if frame.redundancy != self._redundancy:
            self._on_redundancy_change(frame.redundancy, out)
        has_fix = fix >= FIX_FOR_POSITION
        if has_fix is not self._has_fix:
            self._on_fix_change(has_fix, fix, out)

        if has_fix:
            self._position_valid = True
            self._gps_trusted = True
        lat = frame.lat
        lon = frame.lon
        alt = frame.alt
        home = self._home_alt
        if self._position_valid and -90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0:
            lat_e7 = round(lat * 1e7)
            lon_e7 = round(lon * 1e7)
            if home is None and fix >= FIX_FOR_HOME and -math.inf < alt < math.inf:
                home = self._set_home(lat_e7, lon_e7, alt, now, out)
        else:
            lat_e7 = lon_e7 = 0
        if self._gps_trusted and (frame.gps_ms != self._time_ms or frame.gps_ss != self._time_ss):
            self._time_ms = frame.gps_ms
            self._time_ss = frame.gps_ss
            self._time_pending = (frame, now, unix_now)

        self._lat_e7, self._lon_e7 = lat_e7, lon_e7
        ms = (now - self._boot) * 1000.0  # _boot_ms(now), spelled out
        boot_ms = int(ms + 0.5) & UINT32_MAX if 0.0 <= ms < _INF else 0
        # ``always`` and ``never`` first: most rates are one or the other, decided without a call.
        limiter = self._attitude
        if limiter.always or limiter.ready(now):
            out.append(self._attitude_message(frame, boot_ms))
        limiter = self._global_position
        if limiter.always or limiter.ready(now):
            out.append(self._global_position_int(frame, boot_ms, lat_e7, lon_e7, home))
        limiter = self._vfr_hud
        if limiter.always or limiter.ready(now):
            out.append(self._vfr_hud_message(frame))
        gps_raw = self._gps_raw
        if not gps_raw.never:
            # When the GPS part changed (rate permitting) or a keepalive is due.
            part = _gps_part(frame)
            send = part != self._gps_sent and gps_raw.ready(now)
            if send:
                self._gps_keepalive.restart(now)
            elif self._gps_keepalive.ready(now):
                # Book the rate limiter too, so a change just after this one waits its turn.
                gps_raw.restart(now)
                send = True
            if send:
                self._gps_sent = part
                out.append(self._gps_raw_int(frame, unix_now, fix, lat_e7, lon_e7))
        limiter = self._altitude
        if not limiter.never and limiter.ready(now):
            out.append(self._altitude_message(frame, now, home))
        limiter = self._quaternion
        if not limiter.never and limiter.ready(now):
            out.append(self._quaternion_message(frame, boot_ms))
        limiter = self._ahrs2
        if frame.roll2 is not None and not limiter.never and limiter.ready(now):
            out.append(self._ahrs2_message(frame, lat_e7, lon_e7))
        limiter = self._pressure
        if not limiter.never and limiter.ready(now):
            out.append(self._pressure_message(frame, boot_ms))
        limiter = self._gps_input
        if not limiter.never and limiter.ready(now):
            out.append(self._gps_input_message(frame, unix_now, fix, lat_e7, lon_e7))
        return out

    def _set_home(
        self, lat_e7: int, lon_e7: int, alt: float, now: float, out: list[MAVLinkMessage]
    ) -> float:
        """Home is here: kept for the run, and announced (as the vehicle) at once, so that a
        ground station need not ask."""
        self._home_alt = alt
        self._home = (lat_e7, lon_e7, clamp_int(alt * 1000.0, INT32_MIN, INT32_MAX, 0))
        if self.identity.is_vehicle:
            # Beside an autopilot, home is the autopilot's to announce; ours only on request.
            message = self.home_position(now)
            if message is not None:
                out.append(message)
        return alt

    def home_position(self, now: float) -> MAVLinkMessage | None:
        """HOME_POSITION (mavlink-mapping.md), or None while there is no home yet."""
        home = self._home
        if home is None:
            return None
        lat_e7, lon_e7, alt_mm = home
        # x/y/z: the local frame's origin is home itself; q: no rotation; no approach vector.
        return _HomePosition(
            lat_e7,
            lon_e7,
            alt_mm,
            0.0,
            0.0,
            0.0,
            [1.0, 0.0, 0.0, 0.0],
            0.0,
            0.0,
            0.0,
            self._boot_usec(now),
        )

    def message(
        self, name: str, now: float, unix_now: float, stats: DecoderStats
    ) -> MAVLinkMessage | None:
        """The message of rate ``name`` as it would be sent now (MAV_CMD_REQUEST_MESSAGE), or
        None while there is nothing to put in it (no frame yet)."""
        self._now = now
        if name == "heartbeat":
            return self.identity.heartbeat(self._system_status())
        if name == "sys_status":
            return self._sys_status_message(stats)
        if name == "system_time":
            return _SystemTime(self._unix_usec(now), self._boot_ms(now))
        frame = self._frame
        if frame is None:
            return None
        boot_ms = self._boot_ms(now)
        lat_e7, lon_e7, home = self._lat_e7, self._lon_e7, self._home_alt
        if name == "attitude":
            return self._attitude_message(frame, boot_ms)
        if name == "global_position_int":
            return self._global_position_int(frame, boot_ms, lat_e7, lon_e7, home)
        if name == "vfr_hud":
            return self._vfr_hud_message(frame)
        if name == "gps_raw_int":
            return self._gps_raw_int(frame, unix_now, self._fix, lat_e7, lon_e7)
        if name == "altitude":
            return self._altitude_message(frame, now, home)
        if name == "attitude_quaternion":
            return self._quaternion_message(frame, boot_ms)
        if name == "scaled_pressure":
            return self._pressure_message(frame, boot_ms)
        if name == "ahrs2":
            # Nothing to put in it while the frames carry one attitude.
            return None if frame.roll2 is None else self._ahrs2_message(frame, lat_e7, lon_e7)
        if name == "gps_input":
            return self._gps_input_message(frame, unix_now, self._fix, lat_e7, lon_e7)
        raise KeyError(name)

    # The messages sent with every frame spell out f32's and clamp_int's usual case (a value
    # already in range, passed on or rounded) and call them only for the others: the same
    # values, a function call fewer per field.

    def _attitude_message(self, frame: NavFrame, boot_ms: int) -> MAVLinkMessage:
        roll = frame.roll
        pitch = frame.pitch
        yaw = frame.yaw
        roll_rate = frame.roll_rate
        pitch_rate = frame.pitch_rate
        yaw_rate = frame.yaw_rate
        return _Attitude(
            boot_ms,
            roll if -FLT_MAX <= roll <= FLT_MAX else NAN,
            pitch if -FLT_MAX <= pitch <= FLT_MAX else NAN,
            yaw if -_PI <= yaw <= _PI else wrap_pi(yaw),
            roll_rate if -FLT_MAX <= roll_rate <= FLT_MAX else NAN,
            pitch_rate if -FLT_MAX <= pitch_rate <= FLT_MAX else NAN,
            yaw_rate if -FLT_MAX <= yaw_rate <= FLT_MAX else NAN,
        )

    def _vfr_hud_message(self, frame: NavFrame) -> MAVLinkMessage:
        groundspeed = _hypot(frame.velocity_n, frame.velocity_e)
        heading = frame.yaw * RAD_TO_DEG
        alt = frame.alt
        climb = -frame.velocity_d
        return _VfrHud(
            0.0,
            groundspeed if groundspeed <= FLT_MAX else NAN,  # never negative
            round(heading) % 360 if -_INF < heading < _INF else wrap_deg(frame.yaw),
            0,
            alt if -FLT_MAX <= alt <= FLT_MAX else NAN,
            climb if -FLT_MAX <= climb <= FLT_MAX else NAN,
        )

    def _altitude_message(self, frame: NavFrame, now: float, home: float | None) -> MAVLinkMessage:
        alt = frame.alt
        rel = alt - home if home is not None else NAN
        return _Altitude(
            self._boot_usec(now), f32(frame.alt_baro), f32(alt), NAN, f32(rel), NAN, NAN
        )

    def _quaternion_message(self, frame: NavFrame, boot_ms: int) -> MAVLinkMessage:
        q = euler_to_quaternion(frame.roll, frame.pitch, frame.yaw)
        return _AttitudeQuaternion(
            boot_ms,
            q[0],
            q[1],
            q[2],
            q[3],
            f32(frame.roll_rate),
            f32(frame.pitch_rate),
            f32(frame.yaw_rate),
        )

    def _ahrs2_message(self, frame: NavFrame, lat_e7: int, lon_e7: int) -> MAVLinkMessage:
        """The other base's attitude (roll2..yaw2 as the translator sees the frame: see
        ``_in_vertical_base``) at the INS position and altitude."""
        roll2 = frame.roll2
        pitch2 = frame.pitch2
        yaw2 = frame.yaw2
        assert roll2 is not None and pitch2 is not None and yaw2 is not None
        return _Ahrs2(f32(roll2), f32(pitch2), wrap_pi(yaw2), f32(frame.alt), lat_e7, lon_e7)

    def _in_vertical_base(self, frame: NavFrame, out: list[MAVLinkMessage]) -> NavFrame:
        """``frame`` as seen from the vertical base: its two attitudes change places and the
        body rates are turned onto the vertical base's axes, so that every message made from
        roll/pitch/yaw reports the vertical base. A frame without one (116 or 122 bytes) is
        left as it is: the primary base, announced when that starts and when it ends."""
        roll2 = frame.roll2
        pitch2 = frame.pitch2
        yaw2 = frame.yaw2
        if roll2 is None or pitch2 is None or yaw2 is None:
            if self._base_missing is not True:
                self._base_missing = True
                out.append(self.statustext(TEXT_NO_VERTICAL, SEVERITY_WARNING))
            return frame
        if self._base_missing:
            out.append(self.statustext(TEXT_VERTICAL, SEVERITY_NOTICE))
        self._base_missing = False
        primary = (frame.roll, frame.pitch, frame.yaw)
        p, q, r = rates_in_base(
            primary, (roll2, pitch2, yaw2), (frame.roll_rate, frame.pitch_rate, frame.yaw_rate)
        )
        values = list(_frame_values(frame))
        seen = (roll2, pitch2, yaw2, p, q, r, *primary)
        for slot, value in zip(_ATTITUDE_SLOTS, seen, strict=True):
            values[slot] = value
        return NavFrame(*values)

    def _pressure_message(self, frame: NavFrame, boot_ms: int) -> MAVLinkMessage:
        temperature = clamp_int(frame.temperature * 100, INT16_MIN, INT16_MAX, 0)
        return _ScaledPressure(boot_ms, NAN, NAN, temperature, 0)

    def _gps_input_message(
        self, frame: NavFrame, unix_now: float, fix: int, lat_e7: int, lon_e7: int
    ) -> MAVLinkMessage:
        gps_time = None
        if self._gps_trusted:
            gps_time = nav_gps_time(frame, unix_now)
        yaw, _ = self._dual_antenna_heading(frame.HDT, frame.HDG_Dev)
        return gps_input_message(frame, self._gps_id, fix, lat_e7, lon_e7, gps_time, yaw)

    def _global_position_int(
        self, frame: NavFrame, boot_ms: int, lat_e7: int, lon_e7: int, home: float | None
    ) -> MAVLinkMessage:
        alt = frame.alt * 1000.0
        relative = 0
        if home is not None:
            relative = (frame.alt - home) * 1000.0
            relative = (
                round(relative)
                if _INT32_LO <= relative <= _INT32_HI
                else clamp_int(relative, INT32_MIN, INT32_MAX, 0)
            )
        vx = frame.velocity_n * 100.0
        vy = frame.velocity_e * 100.0
        vz = frame.velocity_d * 100.0
        hdg = frame.yaw * RAD_TO_CDEG
        return _GlobalPositionInt(
            boot_ms,
            lat_e7,
            lon_e7,
            round(alt)
            if _INT32_LO <= alt <= _INT32_HI
            else clamp_int(alt, INT32_MIN, INT32_MAX, 0),
            relative,
            round(vx) if _INT16_LO <= vx <= _INT16_HI else clamp_int(vx, INT16_MIN, INT16_MAX, 0),
            round(vy) if _INT16_LO <= vy <= _INT16_HI else clamp_int(vy, INT16_MIN, INT16_MAX, 0),
            round(vz) if _INT16_LO <= vz <= _INT16_HI else clamp_int(vz, INT16_MIN, INT16_MAX, 0),
            round(hdg) % 36000 if -_INF < hdg < _INF else wrap_cdeg(frame.yaw),
        )

    def _gps_raw_int(
        self, frame: NavFrame, unix_now: float, fix: int, lat_e7: int, lon_e7: int
    ) -> MAVLinkMessage:
        time_usec = 0
        if self._gps_trusted:
            t = nav_gps_time(frame, unix_now)
            if t is not None and 0 <= t.unix_usec <= UINT64_MAX:
                time_usec = t.unix_usec
        yaw, hdg_acc = self._dual_antenna_heading(frame.HDT, frame.HDG_Dev)
        return _GpsRawInt(
            time_usec,
            fix,
            lat_e7,
            lon_e7,
            clamp_int(frame.alt_gps * 1000.0, INT32_MIN, INT32_MAX, 0),
            clamp_int(frame.hdop * 100.0, 0, UINT16_MAX, UINT16_MAX),
            clamp_int(frame.vdop * 100.0, 0, UINT16_MAX, UINT16_MAX),
            clamp_int(
                math.hypot(frame.GPS_vn, frame.GPS_ve) * 100.0, 0, UINT16_MAX - 1, UINT16_MAX
            ),
            wrap_cdeg(frame.yaw_gps),
            clamp_int(frame.satellite_num, 0, UINT8_MAX, UINT8_MAX),
            0,  # alt_ellipsoid: not reported
            0,  # h_acc
            0,  # v_acc
            0,  # vel_acc
            hdg_acc,
            yaw,
        )

    def _dual_antenna_heading(self, hdt: float, dev: float) -> tuple[int, int]:
        """GPS_RAW_INT (yaw, hdg_acc) from HDT and HDG_Dev; (0, 0) without a heading."""
        if not (0.0 < hdt <= _FULL_CIRCLE or (hdt == 0.0 and self._dual_antenna)):
            return 0, 0
        hdg_acc = clamp_int(dev * _DEG_E5_PER_RAD, 0, UINT32_MAX, 0) if dev > 0.0 else 0
        return cdeg_north_36000(hdt), hdg_acc

    # -----------------------------------------------------------------------------------------
    # Changes worth a STATUSTEXT

    def _on_state_change(self, state: int, out: list[MAVLinkMessage]) -> None:
        previous = self._state
        self._state = state
        # Problems present in the first frame are news, so the baseline is "no problems".
        changed = (previous or 0) ^ state
        text = self.statustext
        if changed & STATE_COMPASS_NEEDS_CAL:
            if state & STATE_COMPASS_NEEDS_CAL:
                out.append(text("NAV: compass needs calibration", SEVERITY_WARNING))
            else:
                out.append(text("NAV: compass calibration OK", SEVERITY_INFO))
        for bit, name in _FAULTS:
            if changed & bit:
                if state & bit:
                    out.append(text(f"NAV: {name} fault", SEVERITY_CRITICAL))
                else:
                    out.append(text(f"NAV: {name} fault cleared", SEVERITY_NOTICE))
        ahrs = _ahrs_class(state)
        before = None if previous is None else _ahrs_class(previous)
        if ahrs == before:
            return
        if ahrs == AhrsState.ERROR:
            out.append(text("NAV: AHRS error", SEVERITY_CRITICAL))
        elif before is None:
            pass  # initialising or normal at start: nothing to report
        elif ahrs == AhrsState.NORMAL:
            if before == AhrsState.ERROR:
                out.append(text("NAV: AHRS normal", SEVERITY_NOTICE))
            else:
                out.append(text("NAV: AHRS ready", SEVERITY_INFO))
        else:
            # Re-initialising: the filter's position is not one until the next fix.
            self._position_valid = False
            out.append(text("NAV: AHRS re-initialising", SEVERITY_WARNING))

    def _on_redundancy_change(self, redundancy: int, out: list[MAVLinkMessage]) -> None:
        previous = self._redundancy
        self._redundancy = redundancy
        if previous is None:
            return  # the first frame's selection is the baseline
        for shift, sensor, names in _REDUNDANCY:
            source = (redundancy >> shift) & 0x03
            if source != (previous >> shift) & 0x03:
                name = names[source] if source < len(names) else f"source {source}"
                out.append(self.statustext(f"NAV: {sensor} now {name}", SEVERITY_NOTICE))

    def _on_fix_change(self, has_fix: bool, fix: int, out: list[MAVLinkMessage]) -> None:
        previous = self._has_fix
        self._has_fix = has_fix
        if previous is None:
            return  # the first frame's fix state is the baseline
        if has_fix:
            out.append(self.statustext(f"NAV: GPS {_FIX_NAMES[fix]} fix", SEVERITY_INFO))
        else:
            out.append(self.statustext("NAV: GPS fix lost", SEVERITY_WARNING))

    def _resume(self, out: list[MAVLinkMessage]) -> None:
        """The first frame after a silence (or after a reconnection)."""
        self._silent = False
        if self._silence_reported:
            out.append(self.statustext("NAV: receiving device data", SEVERITY_NOTICE))
        self._silence_reported = False

    def _go_silent(self) -> None:
        """No frames: what the device says next may come from a rebooted unit."""
        self._silent = True
        self._position_valid = False
        self._gps_trusted = False
        self._time_ms = self._time_ss = None

    # -----------------------------------------------------------------------------------------
    # Periodic

    def tick(self, now: float, unix_now: float, connected: bool, stats: DecoderStats) -> Output:
        """The periodic messages due at ``now``, and STATUSTEXTs for link changes.

        Any moment will do: a tick that comes for something else (a calibration poll, a change
        of the serial port) sends no periodic message before its slot."""
        out: list[MAVLinkMessage] = []
        self._now = now
        self._tick_at = now
        last = self._last_frame_at
        if last is not None and now - last >= RATE_IDLE:
            self._frame_rate = 0.0
            self._window_start = None
        if connected != self._connected:
            self._on_connection_change(connected, now, out)
        if connected:
            self._port_opened = True
        if (
            connected
            and not self._silence_reported
            and now - self._silence_since() >= self._silent_timeout
        ):
            self._silence_reported = True
            if not self._silent:
                self._go_silent()
            text = f"NAV: no data from device for {self._silent_timeout:g} s"
            out.append(self.statustext(text, SEVERITY_CRITICAL))
        # The floor as it was before this tick: messages due together all go out together.
        floor = self._periodic_floor
        sent = len(out)
        if self._slot(self._heartbeat, now, floor):
            out.append(self.identity.heartbeat(self._system_status()))
        if self._slot(self._sys_status, now, floor):
            out.append(self._sys_status_message(stats))
        if self._slot(self._system_time, now, floor):
            out.append(_SystemTime(self._unix_usec(now), self._boot_ms(now)))
        if len(out) > sent:
            self._periodic_floor = now + PERIODIC_MIN_INTERVAL
        return Output(out)

    def _slot(self, limiter: RateLimiter, now: float, floor: float) -> bool:
        """A periodic message's limiter asked only at or after its slot (see ``tick``)."""
        due = limiter.next_due(now)
        if due is None or now < max(due, floor) - SLOT_EARLY:
            return False
        return limiter.ready(now)

    def next_due(self, now: float) -> float | None:
        """When :meth:`tick` next has something to do, as of the latest ``tick`` or ``on_frame``
        (``now`` is the present, for a schedule not started yet); None: nothing until the serial
        port opens. Nothing is booked, and the answer only changes with a frame, a tick or a
        change of rate or timeout.

        That is the earliest periodic slot; while the port is open, the moment the device counts
        as silent; and while it is silent, a look every ``silent_timeout``: the frame that ends
        a silence wakes nobody, and if the device stops again its silence must still be reported
        on time (the look finds the new deadline)."""
        due = math.inf
        for limiter in (self._heartbeat, self._sys_status, self._system_time):
            slot = limiter.next_due(now)
            if slot is not None and slot < due:
                due = slot
        if due < self._periodic_floor:
            due = self._periodic_floor
        if self._connected:
            if not self._silence_reported:
                due = min(due, self._silence_since() + self._silent_timeout)
            else:
                due = min(due, self._tick_at + self._silent_timeout)
        return None if due == math.inf else due

    def _silence_since(self) -> float:
        """Silence is counted from the latest frame, or from the port's opening if later."""
        last = self._last_frame_at
        return max(self._silence_ref, last) if last is not None else self._silence_ref

    def _on_connection_change(self, connected: bool, now: float, out: list[MAVLinkMessage]) -> None:
        self._connected = connected
        if connected:
            # Give the device silent_timeout from now to start talking before calling it silent.
            self._silence_ref = now
            self._silence_reported = False
            out.append(self.statustext("NAV: serial port open", SEVERITY_NOTICE))
        else:
            self._go_silent()
            self._silence_reported = True  # the port's loss says it all
            # A frame came through it, so it was open even if no tick saw it so.
            if self._port_opened or self._frame is not None:
                out.append(self.statustext("NAV: serial port lost", SEVERITY_CRITICAL))

    def _system_status(self) -> int:
        frame = self._frame
        if frame is None or self._silent or not self._connected:
            return _ml.MAV_STATE_CRITICAL
        ahrs = _ahrs_class(frame.state)
        if ahrs == AhrsState.INITIALISING:
            return _ml.MAV_STATE_BOOT
        if ahrs == AhrsState.NORMAL:
            return _ml.MAV_STATE_ACTIVE
        return _ml.MAV_STATE_CRITICAL

    def _sensor_health(self) -> int:
        frame = self._frame
        if frame is None or self._silent or not self._connected:
            return 0
        state = frame.state
        health = 0
        if not state & STATE_GYRO_FAULT:
            health |= _SENSOR_GYRO
        if not state & STATE_ACCEL_FAULT:
            health |= _SENSOR_ACCEL
        if not state & (STATE_COMPASS_FAULT | STATE_COMPASS_NEEDS_CAL):
            health |= _SENSOR_MAG
        if not state & STATE_BARO_FAULT:
            health |= _SENSOR_BARO
        if self._fix >= FIX_FOR_HOME:
            health |= _SENSOR_GPS
        if _ahrs_class(state) == AhrsState.NORMAL:
            health |= _SENSOR_AHRS
        return health

    def _sys_status_message(self, stats: DecoderStats) -> MAVLinkMessage:
        present = SENSORS_PRESENT if self._frame is not None else 0
        decoded = stats.frames_decoded
        dropped = stats.frames_dropped
        new_decoded = decoded - self._prev_decoded
        new_dropped = dropped - self._prev_dropped
        if new_decoded < 0 or new_dropped < 0:
            # A fresh decoder (the port was reopened): its counters started again from zero.
            new_decoded, new_dropped = decoded, dropped
        self._prev_decoded, self._prev_dropped = decoded, dropped
        seen = new_decoded + new_dropped
        drop_rate = clamp_int(new_dropped * 10000 / seen, 0, 10000, 0) if seen > 0 else 0
        return _SysStatus(
            present,
            present,
            self._sensor_health() & present | _GEOFENCE_NOT_BREACHED,
            0,  # load: not measured
            UINT16_MAX,  # voltage_battery: not sent
            -1,  # current_battery: not sent
            -1,  # battery_remaining: not sent
            drop_rate,
            min(dropped, UINT16_MAX),
            min(stats.bad_checksum, UINT16_MAX),
            min(stats.bad_length, UINT16_MAX),
            min(stats.unknown_id, UINT16_MAX),
            min(stats.odd_length, UINT16_MAX),
        )

    # -----------------------------------------------------------------------------------------
    # Time

    def _boot_ms(self, now: float) -> int:
        """time_boot_ms: wraps after 49.7 days, as an autopilot's uint32 counter does."""
        ms = (now - self._boot) * 1000.0
        if not 0.0 <= ms < math.inf:
            return 0
        return int(ms + 0.5) & UINT32_MAX

    def _boot_usec(self, now: float) -> int:
        usec = (now - self._boot) * 1e6
        if not 0.0 <= usec < UINT64_MAX:
            return 0
        return int(usec + 0.5)

    def _resolve_pending_time(self) -> None:
        """Resolve the latest new GPS clock reading: done here, at 1 Hz, not for every frame."""
        pending = self._time_pending
        if pending is None:
            return
        self._time_pending = None
        frame, at, unix_at = pending
        t = nav_gps_time(frame, unix_at)
        if t is not None:
            self._time_anchor = (t.unix_usec, at)

    def _unix_usec(self, now: float) -> int:
        """The current UTC UNIX time in µs from the GPS clock, or 0 while it is not known."""
        self._resolve_pending_time()
        anchor = self._time_anchor
        if anchor is None:
            return 0
        elapsed = (now - anchor[1]) * 1e6
        if not -math.inf < elapsed < math.inf:
            return 0
        # Integer µs plus the elapsed time, so the anchor itself stays exact.
        usec = anchor[0] + round(elapsed)
        return usec if 0 <= usec <= UINT64_MAX else 0

    # -----------------------------------------------------------------------------------------
    # For others

    def statustext(self, text: str, severity: int) -> MAVLinkMessage:
        """A STATUSTEXT: ASCII (others become "?"), truncated to its 50 characters."""
        data = text.encode("ascii", "replace")[:STATUSTEXT_MAX]
        return _Statustext(min(max(int(severity), 0), 7), data)

    def _count_frame(self, now: float) -> None:
        start = self._window_start
        if start is None:  # the first frame, or the first after a silence: it opens the window
            self._window_start, self._window_frames = now, 0
            return
        self._window_frames += 1
        if now - start >= RATE_WINDOW:
            self._frame_rate = self._window_frames / (now - start)
            self._window_start, self._window_frames = now, 0

    @property
    def position_valid(self) -> bool:
        """Whether lat/lon are a position now (the module docstring's rule): MQTT's too."""
        return self._position_valid

    def state(self) -> DeviceState:
        """The last known state of the device (core/state.py), for every reader."""
        self._resolve_pending_time()
        frame = self._frame
        ahrs: str | None = None
        if frame is not None:
            ahrs = AhrsState(_ahrs_class(frame.state)).name.lower()
        return DeviceState(
            silent=self._silent or frame is None,  # a device never heard is silent too
            silent_timeout=self._silent_timeout,
            frames=self._frames_seen,
            last_frame_at=self._last_frame_at,
            frame_rate_hz=self._frame_rate,
            fix_type=self._fix if frame is not None else None,
            satellites=frame.satellite_num if frame is not None else None,
            ahrs=ahrs,
            position_valid=self._position_valid,
            home_alt=self._home_alt,
            gps_time_known=self._time_anchor is not None,
            attitude_base=self._base_in_use() if frame is not None else None,
            attitude_wanted=self.attitude_base,
        )

    def _base_in_use(self) -> str:
        """The base ATTITUDE reported for the latest frame: the one asked for, or the primary
        while the frames carry no vertical attitude."""
        if self._vertical and not self._base_missing:
            return ATTITUDE_BASE_VERTICAL
        return ATTITUDE_BASE_PRIMARY
