"""NAV frames to MAVLink messages, as mavlink-mapping.md specifies; no I/O, no clock.

The caller passes every time in: ``now`` (monotonic seconds) and ``unix_now`` (the host's UTC
wall clock, used only to resolve the 10-bit GPS week). ``on_frame`` answers each NavFrame with the
messages it causes; ``tick`` answers with the periodic ones and with what the passage of time
reveals (silence), and ``next_due`` says when ``tick`` next has something to do, so that the
daemon sleeps until then instead of ticking at a fixed rate. Every message returned packs: see
``units.py`` for how values are kept within their fields (integers rounded, clamped, NaN/±inf
to the field's "unknown"; floats that are not finite become NaN).

Per frame, each at most at its configured rate (``inf`` = every frame); what each message is
(its rate's name, id, default, parameter...) is its row of the stream table, ``core/streams.py``,
and its fields are filled by its builder (``core/messages.py``, whose docstring says how).
Position, home and the GPS time below are the translator's, and the builders read them from it.

Mounting bases: 134-byte frames carry a second ("vertical mode") attitude, roll2/pitch2/yaw2.
With ``device.attitude_base = "vertical"`` each such frame is first seen from that base: its two
attitudes change places and the body rates are turned onto the vertical base's axes, so every
message made from roll/pitch/yaw (ATTITUDE, ATTITUDE_QUATERNION, VFR_HUD heading,
GLOBAL_POSITION_INT hdg) reports the vertical base and AHRS2 the primary. A frame without one is
reported in the primary base; a STATUSTEXT says so when that starts and when it ends.
ATTITUDE_QUATERNION.repr_offset_q is always 0 (no display rotation): QGroundControl would show
the attitude turned by it, not the base chosen.

Rates change at run time (``set_rate``, from stream control and parameters: streams.py,
params.py); ``configured_rate`` is what "default" restores. The translator is built from plain
values (``core/settings.py``), never from the configuration's models. ``message`` builds any of
these messages on request (MAV_CMD_REQUEST_MESSAGE) from the latest frame, outside the schedules.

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
from collections.abc import Callable
from dataclasses import fields
from operator import attrgetter

from navbridge.core.output import Output
from navbridge.core.settings import TranslatorSettings
from navbridge.core.state import DeviceState
from navbridge.core.streams import MAX_RATE_HZ, STREAMS, Stream
from navbridge.mavlink.dialect import MAVLinkMessage
from navbridge.mavlink.dialect import mavlink as _ml
from navbridge.mavlink.gpstime import GpsTime, nav_gps_time
from navbridge.mavlink.rates import RateLimiter
from navbridge.mavlink.statustext import CRITICAL, INFO, NOTICE, WARNING, statustext
from navbridge.mavlink.units import (
    INT32_MAX,
    INT32_MIN,
    RAD_TO_DEG,
    UINT32_MAX,
    UINT64_MAX,
    cdeg_north_36000,
    clamp_int,
    rates_in_base,
)
from navbridge.nav.decoder import DecoderStats
from navbridge.nav.frames import NavFrame
from navbridge.nav.names import (
    AHRS_NAMES,
    FAULTS,
    FIX_BY_STATUS,
    REDUNDANCY,
    STATE_ACCEL_FAULT,
    STATE_AHRS_MASK,
    STATE_BARO_FAULT,
    STATE_COMPASS_FAULT,
    STATE_COMPASS_NEEDS_CAL,
    STATE_GYRO_FAULT,
    AhrsState,
    GpsStatus,
)

_HomePosition = _ml.MAVLink_home_position_message

_SENSOR_GYRO = _ml.MAV_SYS_STATUS_SENSOR_3D_GYRO
_SENSOR_ACCEL = _ml.MAV_SYS_STATUS_SENSOR_3D_ACCEL
_SENSOR_MAG = _ml.MAV_SYS_STATUS_SENSOR_3D_MAG
_SENSOR_BARO = _ml.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
_SENSOR_GPS = _ml.MAV_SYS_STATUS_SENSOR_GPS
_SENSOR_AHRS = _ml.MAV_SYS_STATUS_AHRS

# The gps_status a frame must report for a position (2D) and for home and GPS health (3D).
FIX_FOR_POSITION = int(GpsStatus.FIX_2D)
FIX_FOR_HOME = int(GpsStatus.FIX_3D)
_MAX_FIX = int(GpsStatus.RTK_FIXED)

# device.attitude_base: which mounting base ATTITUDE and all made from roll/pitch/yaw report.
ATTITUDE_BASE_PRIMARY = "primary"
ATTITUDE_BASE_VERTICAL = "vertical"
ATTITUDE_BASES = (ATTITUDE_BASE_PRIMARY, ATTITUDE_BASE_VERTICAL)
TEXT_NO_VERTICAL = "NAV: no vertical attitude; ATTITUDE is primary"
TEXT_VERTICAL = "NAV: ATTITUDE is the vertical base"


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
_FULL_CIRCLE = 2.0 * math.pi


def _ahrs_class(state: int) -> int:
    """The AHRS state bits, undocumented values (3..7) counting as an error."""
    ahrs = state & STATE_AHRS_MASK
    return ahrs if ahrs <= AhrsState.NORMAL else AhrsState.ERROR


class _Scheduled:
    """A stream's schedule: its row, its limiter and, for one sent on change, its keepalive."""

    __slots__ = ("keepalive", "limiter", "sent", "stream")

    def __init__(self, stream: Stream) -> None:
        self.stream = stream
        self.limiter = RateLimiter(0.0)
        self.keepalive = RateLimiter(0.0)
        self.sent: object = None  # the part of the frame last sent (``on_change``)

    def changed(self, frame: NavFrame, now: float) -> bool:
        """For a stream sent on change: whether it goes with ``frame``, because its part of the
        frame changed (rate permitting) or because its keepalive is due."""
        on_change = self.stream.on_change
        assert on_change is not None
        limiter = self.limiter
        part = on_change(frame)
        if part != self.sent and limiter.ready(now):
            self.keepalive.restart(now)
        elif self.keepalive.ready(now):
            # Book the rate limiter too, so a change just after this one waits its turn.
            limiter.restart(now)
        else:
            return False
        self.sent = part
        return True


# A per-frame stream as on_frame goes through them: its builder, its limiter, what a frame
# needs to have for it, and for one sent on change what decides instead of the limiter alone.
_PerFrame = tuple[
    Callable[..., MAVLinkMessage | None],
    RateLimiter,
    Callable[[NavFrame], bool] | None,
    Callable[[NavFrame, float], bool] | None,
]


class Translator:
    """NavFrames in, MAVLink messages out; see the module docstring for the mapping."""

    def __init__(self, settings: TranslatorSettings, boot_time: float) -> None:
        self.identity = settings.identity
        self._boot = boot_time
        self._dual_antenna = settings.dual_antenna
        self._silent_timeout = settings.silent_timeout
        self._vertical = settings.attitude_base == ATTITUDE_BASE_VERTICAL
        # Whether the latest frame lacked the vertical attitude that was asked for (None: no
        # frame since the base was chosen), so that only a change is announced.
        self._base_missing: bool | None = None

        self.gps_id = settings.gps_id
        # The streams in use (an optional one only when enabled), in the table's order.
        self.streams = tuple(s for s in STREAMS if s.name in settings.rates)
        # One schedule per stream of the table, its limiter replaced whole by ``set_rate``.
        self._configured: dict[str, float] = {
            s.name: _every_frame_above_max(settings.rates.get(s.name, 0.0)) for s in STREAMS
        }
        self._scheduled = {s.name: _Scheduled(s) for s in STREAMS}
        self._periodic = [x for x in self._scheduled.values() if not x.stream.per_frame]
        self._per_frame: list[_PerFrame] = []  # those not off, in the table's order
        for name, hz in self._configured.items():
            self.set_rate(name, hz)

        # What the builders read (core/messages.py: Source), as of the frame or tick answered.
        self.boot_ms = 0
        self.unix_now = 0.0
        self.lat_e7 = self.lon_e7 = 0  # the position last sent (0/0: none)
        self.stats = DecoderStats()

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

    def rate(self, name: str) -> float:
        """The current rate of stream ``name`` (core/streams.py) in Hz."""
        return self._scheduled[name].limiter.rate_hz

    def configured_rate(self, name: str) -> float:
        """The rate the configuration gave ``name``: what "default" restores."""
        return self._configured[name]

    def set_rate(self, name: str, hz: float) -> None:
        """Change a message's rate from now on; raises KeyError/ValueError for a bad one, one
        below the stream's floor included (callers refuse that before they get here)."""
        scheduled = self._scheduled[name]
        stream = scheduled.stream
        if stream.min_hz and not hz >= stream.min_hz:
            raise ValueError(f"{stream.message} at {hz} Hz: it is never below {stream.min_hz} Hz")
        hz = _every_frame_above_max(hz)
        scheduled.limiter = RateLimiter(hz)
        if stream.on_change is not None:
            scheduled.keepalive = RateLimiter(min(stream.keepalive_hz, hz) if hz else 0.0)
        self._per_frame = [
            (x.stream.build, x.limiter, x.stream.needs, x.changed if x.stream.on_change else None)
            for x in self._scheduled.values()
            if x.stream.per_frame and not x.limiter.never
        ]

    @property
    def dual_antenna(self) -> bool:
        return self._dual_antenna

    @property
    def fix(self) -> int:
        """gps_status of the latest frame, undocumented values as 0."""
        return self._fix

    @property
    def home_alt(self) -> float | None:
        return self._home_alt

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

        self.lat_e7, self.lon_e7 = lat_e7, lon_e7
        self.boot_ms = self._boot_ms(now)
        self.unix_now = unix_now
        for build, limiter, needs, changed in self._per_frame:
            if needs is not None and not needs(frame):
                continue
            if changed is None:
                if not (limiter.always or limiter.ready(now)):
                    continue
            elif not changed(frame, now):
                continue
            message = build(frame, self)
            if message is not None:
                out.append(message)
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
        """The message of stream ``name`` as it would be sent now (MAV_CMD_REQUEST_MESSAGE), or
        None while there is nothing to put in it (no frame yet)."""
        scheduled = self._scheduled[name]
        self._now = now
        self.boot_ms = self._boot_ms(now)
        self.unix_now = unix_now
        self.stats = stats
        frame = self._frame
        if scheduled.stream.per_frame and frame is None:
            return None
        return scheduled.stream.build(frame, self)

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
                out.append(statustext(TEXT_NO_VERTICAL, WARNING))
            return frame
        if self._base_missing:
            out.append(statustext(TEXT_VERTICAL, NOTICE))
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

    def gps_time(self, frame: NavFrame) -> GpsTime | None:
        """The frame's GPS time, once its clock fields are trusted (see the docstring)."""
        return nav_gps_time(frame, self.unix_now) if self._gps_trusted else None

    def gps_heading(self, frame: NavFrame) -> tuple[int, int]:
        """GPS_RAW_INT (yaw, hdg_acc) from HDT and HDG_Dev; (0, 0) without a heading."""
        return self._dual_antenna_heading(frame.HDT, frame.HDG_Dev)

    def _dual_antenna_heading(self, hdt: float, dev: float) -> tuple[int, int]:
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
        if changed & STATE_COMPASS_NEEDS_CAL:
            if state & STATE_COMPASS_NEEDS_CAL:
                out.append(statustext("NAV: compass needs calibration", WARNING))
            else:
                out.append(statustext("NAV: compass calibration OK", INFO))
        for fault in FAULTS:
            if changed & fault.bit:
                if state & fault.bit:
                    out.append(statustext(f"NAV: {fault.label} fault", CRITICAL))
                else:
                    out.append(statustext(f"NAV: {fault.label} fault cleared", NOTICE))
        ahrs = _ahrs_class(state)
        before = None if previous is None else _ahrs_class(previous)
        if ahrs == before:
            return
        if ahrs == AhrsState.ERROR:
            out.append(statustext("NAV: AHRS error", CRITICAL))
        elif before is None:
            pass  # initialising or normal at start: nothing to report
        elif ahrs == AhrsState.NORMAL:
            if before == AhrsState.ERROR:
                out.append(statustext("NAV: AHRS normal", NOTICE))
            else:
                out.append(statustext("NAV: AHRS ready", INFO))
        else:
            # Re-initialising: the filter's position is not one until the next fix.
            self._position_valid = False
            out.append(statustext("NAV: AHRS re-initialising", WARNING))

    def _on_redundancy_change(self, redundancy: int, out: list[MAVLinkMessage]) -> None:
        previous = self._redundancy
        self._redundancy = redundancy
        if previous is None:
            return  # the first frame's selection is the baseline
        for selection in REDUNDANCY:
            value = selection.value(redundancy)
            if value != selection.value(previous):
                source = selection.source(redundancy)
                name = f"source {value}" if source is None else source.label
                out.append(statustext(f"NAV: {selection.label} now {name}", NOTICE))

    def _on_fix_change(self, has_fix: bool, fix: int, out: list[MAVLinkMessage]) -> None:
        previous = self._has_fix
        self._has_fix = has_fix
        if previous is None:
            return  # the first frame's fix state is the baseline
        if has_fix:
            out.append(statustext(f"NAV: GPS {FIX_BY_STATUS[fix].kind} fix", INFO))
        else:
            out.append(statustext("NAV: GPS fix lost", WARNING))

    def _resume(self, out: list[MAVLinkMessage]) -> None:
        """The first frame after a silence (or after a reconnection)."""
        self._silent = False
        if self._silence_reported:
            out.append(statustext("NAV: receiving device data", NOTICE))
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
            out.append(statustext(text, CRITICAL))
        # The floor as it was before this tick: messages due together all go out together.
        floor = self._periodic_floor
        sent = len(out)
        self.stats = stats
        self.boot_ms = self._boot_ms(now)
        for scheduled in self._periodic:
            if self._slot(scheduled.limiter, now, floor):
                message = scheduled.stream.build(self._frame, self)
                if message is not None:
                    out.append(message)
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
        for scheduled in self._periodic:
            slot = scheduled.limiter.next_due(now)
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
            out.append(statustext("NAV: serial port open", NOTICE))
        else:
            self._go_silent()
            self._silence_reported = True  # the port's loss says it all
            # A frame came through it, so it was open even if no tick saw it so.
            if self._port_opened or self._frame is not None:
                out.append(statustext("NAV: serial port lost", CRITICAL))

    def system_status(self) -> int:
        """HEARTBEAT.system_status (see the module docstring)."""
        frame = self._frame
        if frame is None or self._silent or not self._connected:
            return _ml.MAV_STATE_CRITICAL
        ahrs = _ahrs_class(frame.state)
        if ahrs == AhrsState.INITIALISING:
            return _ml.MAV_STATE_BOOT
        if ahrs == AhrsState.NORMAL:
            return _ml.MAV_STATE_ACTIVE
        return _ml.MAV_STATE_CRITICAL

    def sensor_health(self) -> int:
        """SYS_STATUS's healthy sensors (see the module docstring)."""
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

    def drop_rate(self) -> int:
        """SYS_STATUS.drop_rate_comm: frames dropped since the previous one, in 0.01 %."""
        stats = self.stats
        decoded = stats.frames_decoded
        dropped = stats.frames_dropped
        new_decoded = decoded - self._prev_decoded
        new_dropped = dropped - self._prev_dropped
        if new_decoded < 0 or new_dropped < 0:
            # A fresh decoder (the port was reopened): its counters started again from zero.
            new_decoded, new_dropped = decoded, dropped
        self._prev_decoded, self._prev_dropped = decoded, dropped
        seen = new_decoded + new_dropped
        return clamp_int(new_dropped * 10000 / seen, 0, 10000, 0) if seen > 0 else 0

    # -----------------------------------------------------------------------------------------
    # Time

    def _boot_ms(self, now: float) -> int:
        """time_boot_ms: wraps after 49.7 days, as an autopilot's uint32 counter does."""
        ms = (now - self._boot) * 1000.0
        if not 0.0 <= ms < math.inf:
            return 0
        return int(ms + 0.5) & UINT32_MAX

    def boot_usec(self) -> int:
        """The bridge's boot time in µs (ALTITUDE, HOME_POSITION.time_usec) as of now."""
        return self._boot_usec(self._now)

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

    def unix_usec(self) -> int:
        """The current UTC UNIX time in µs from the GPS clock, or 0 while it is not known."""
        return self._unix_usec(self._now)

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
            ahrs = AHRS_NAMES[_ahrs_class(frame.state)]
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
