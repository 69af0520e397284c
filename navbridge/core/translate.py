"""NAV frames to MAVLink messages (docs/mavlink-mapping.md): the schedule of every stream of the
table (core/streams.py) and what the frames so far say. No I/O, no clock: ``on_frame`` answers a
frame, ``tick`` the passage of time, ``next_due`` says when to tick next, and every time is passed
in. Its parts: position.py (position, home), gpsclock.py, arrivals.py (frame rate), vertical.py (the
vertical base) and device_watch.py, which finds every change of the device's state (status bits,
fix, attitude base, port, silence) and makes its STATUSTEXTs and events."""

from __future__ import annotations

import math
from collections.abc import Callable

from navbridge.core.arrivals import RATE_IDLE, FrameFloor, FrameRate
from navbridge.core.baud import LineNote
from navbridge.core.device_status import ahrs_class
from navbridge.core.device_watch import DeviceWatch
from navbridge.core.gpsclock import GpsClock
from navbridge.core.output import Output
from navbridge.core.position import (
    FIX_FOR_HOME,
    FIX_FOR_POSITION,
    Home,
    gps_heading,
    home_at,
    home_position,
)
from navbridge.core.position import MAX_FIX as _MAX_FIX
from navbridge.core.settings import TranslatorSettings
from navbridge.core.state import DeviceState
from navbridge.core.streams import MAX_RATE_HZ, STREAMS, Stream
from navbridge.core.unit import spare_imu
from navbridge.core.vertical import (
    ATTITUDE_BASE_PRIMARY,
    ATTITUDE_BASE_VERTICAL,
    ATTITUDE_BASES,
    VerticalBase,
)
from navbridge.mavlink.dialect import Fields, MAVLinkMessage, Message, message_of
from navbridge.mavlink.gpstime import GpsTime, nav_gps_time
from navbridge.mavlink.rates import RateLimiter
from navbridge.mavlink.statustext import NOTICE, WARNING, statustext
from navbridge.mavlink.units import UINT32_MAX, UINT64_MAX, clamp_int
from navbridge.nav.decoder import DecoderStats
from navbridge.nav.frames import NavFrame
from navbridge.nav.names import AHRS_NAMES

# The periodic messages' shortest interval: "every frame" (inf) or a rate above 20 Hz gives one
# per 50 ms (not a wake-up per ms).
PERIODIC_MIN_INTERVAL = 0.05
# A tick this close before a slot takes it: float rounding of a time computed one way and a
# slot computed another must not push a message to the next tick.
SLOT_EARLY = 1e-3


def _every_frame_above_max(hz: float) -> float:
    return math.inf if hz > MAX_RATE_HZ else hz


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
    Callable[..., Fields | None],
    RateLimiter,
    Callable[[NavFrame], bool] | None,
    Callable[[NavFrame, float], bool] | None,
]


class Translator:
    """NavFrames in, MAVLink messages out (docs/mavlink-mapping.md)."""

    def __init__(self, settings: TranslatorSettings, boot_time: float) -> None:
        self.identity = settings.identity
        self._boot = boot_time
        self._dual_antenna = settings.dual_antenna
        # The vertical base, while it is the one asked for.
        self._vertical: VerticalBase | None = None
        self._wanted = ATTITUDE_BASE_PRIMARY
        if settings.attitude_base == ATTITUDE_BASE_VERTICAL:
            self._vertical = VerticalBase()
            self._wanted = ATTITUDE_BASE_VERTICAL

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

        # What the builders read (core/messages.py: BuildContext), as of the frame or tick answered.
        self.boot_ms = 0
        self.unix_now = 0.0
        self.lat_e7 = self.lon_e7 = 0  # the position last sent (0/0: none)
        self.stats = DecoderStats()

        # The latest frame and what has been concluded from the frames so far; the device's
        # state, its changes and their events: the watch's (take its events with watch.take()).
        self._frame: NavFrame | None = None
        self._last_frame_at: float | None = None
        self._fix = 0  # gps_status of the latest frame, undocumented values as 0
        self._streaming_since: float | None = None
        self._spare_imu_seen = False
        self.watch = DeviceWatch(settings.silent_timeout, boot_time, self.state)
        self._position_valid = False
        self._gps_trusted = False  # the clock fields mean something (a fix since silence)
        # Read by the builders for every frame: an attribute, not a property's call.
        self.home_alt: float | None = None
        self._home: Home | None = None

        # GPS time: the frame whose clock fields last changed, resolved lazily at 1 Hz.
        self._time_ms: int | None = None
        self._time_ss: int | None = None
        self._time_pending: tuple[NavFrame, float, float] | None = None  # frame, now, unix_now
        self._gps_clock = GpsClock()

        self._now = boot_time  # the latest time given, for boot_usec() and unix_usec()
        # No periodic message before this: PERIODIC_MIN_INTERVAL after the latest one.
        self._periodic_floor = -math.inf

        self._rate = FrameRate()
        # The streams in use that need frames often enough (GPS_INPUT), each with its watch.
        self._floors = [(s, FrameFloor()) for s in self.streams if s.frames_needed_hz]
        self._count_frame = self._rate.count  # bound once: on_frame calls it for every frame
        # The decoder counters at the previous SYS_STATUS.
        self._prev_decoded = 0
        self._prev_dropped = 0

    # -----------------------------------------------------------------------------------------
    # Rates, changed live by the ground station (stream_control.py, params.py)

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
        if not stream.allows(hz):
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

    @dual_antenna.setter
    def dual_antenna(self, value: bool) -> None:
        self._dual_antenna = bool(value)

    @property
    def fix(self) -> int:
        """gps_status of the latest frame, undocumented values as 0."""
        return self._fix

    @property
    def attitude_base(self) -> str:
        """The base asked for: "primary" or "vertical" (core/vertical.py)."""
        return self._wanted

    @attitude_base.setter
    def attitude_base(self, base: str) -> None:
        if base not in ATTITUDE_BASES:
            raise ValueError(f"attitude base {base!r} is not one of {', '.join(ATTITUDE_BASES)}")
        vertical = base == ATTITUDE_BASE_VERTICAL
        self._vertical = VerticalBase() if vertical else None
        self._wanted = ATTITUDE_BASE_VERTICAL if vertical else ATTITUDE_BASE_PRIMARY
        self.watch.wanted = None  # a new choice: a fallback is announced afresh under it

    @property
    def silent_timeout(self) -> float:
        return self.watch.silence.silent_timeout

    @silent_timeout.setter
    def silent_timeout(self, seconds: float) -> None:
        if not 0.0 < seconds < math.inf:
            raise ValueError(f"silent timeout {seconds} is not > 0")
        self.watch.silence.silent_timeout = seconds

    @property
    def frame_rate(self) -> float:
        """Frames per second over the latest RATE_WINDOW (core/arrivals.py)."""
        return self._rate.hz

    @property
    def position_valid(self) -> bool:
        """Whether lat/lon are a position now (core/position.py): MQTT's too."""
        return self._position_valid

    # -----------------------------------------------------------------------------------------
    # Per frame

    def on_frame(self, frame: NavFrame, now: float, unix_now: float) -> list[Message]:
        """The messages ``frame``, received at ``now``, causes."""
        out: list[Message] = []
        vertical = self._vertical
        if vertical:
            frame = vertical.see(frame)
        self._now = now
        self._frame = frame
        watch = self.watch
        watch.frames += 1
        self._last_frame_at = now
        self._count_frame(now)

        fix = frame.gps_status
        if not 0 <= fix <= _MAX_FIX:
            fix = 0
        self._fix = fix
        # The watch only for a frame that changes something it watches: these few comparisons
        # are all the others cost. The base asked for changes only by the setter, which clears
        # the watch's; the base in use only with the vertical one asked for (its values are
        # core/vertical.py's constants).
        if (
            watch.silent
            or frame.state != watch.state
            or frame.redundancy != watch.redundancy
            or fix != watch.fix
            or watch.wanted is None
            or (vertical and vertical.in_use is not watch.base)
        ):
            self._see(frame, fix, now, out)

        if fix >= FIX_FOR_POSITION:
            self._position_valid = True
            self._gps_trusted = True
        lat = frame.lat
        lon = frame.lon
        alt = frame.alt
        home = self.home_alt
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
        self, lat_e7: int, lon_e7: int, alt: float, now: float, out: list[Message]
    ) -> float:
        """Home is here: kept for the run, and announced (as the vehicle) at once, so that a
        ground station need not ask."""
        self.home_alt = alt
        self._home = home_at(lat_e7, lon_e7, alt)
        if self.identity.is_vehicle:
            # Beside an autopilot, home is the autopilot's to announce; ours only on request.
            out.append(home_position(self._home, self._boot_usec(now)))
        return alt

    def home_position(self, now: float) -> MAVLinkMessage | None:
        """HOME_POSITION, or None while there is no home yet."""
        home = self._home
        return None if home is None else home_position(home, self._boot_usec(now))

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
        fields = scheduled.stream.build(frame, self)
        return None if fields is None else message_of(fields)

    def gps_time(self, frame: NavFrame) -> GpsTime | None:
        """The frame's GPS time, once its clock fields are trusted (a fix since silence)."""
        return nav_gps_time(frame, self.unix_now) if self._gps_trusted else None

    def gps_heading(self, frame: NavFrame) -> tuple[int, int]:
        """GPS_RAW_INT (yaw, hdg_acc) from HDT and HDG_Dev; (0, 0) without a heading (or a fix)."""
        return gps_heading(frame.HDT, frame.HDG_Dev, self._dual_antenna, self._fix)

    # -----------------------------------------------------------------------------------------
    # The device's changes (core/device_watch.py)

    def _see(self, frame: NavFrame, fix: int, now: float, out: list[Message]) -> None:
        if self._streaming_since is None:  # the first frame, or the first after a silence
            self._streaming_since = now
        if self.watch.see(frame, fix, self._base_in_use(), self._wanted, out):
            # Re-initialising: the filter's position is not one until the next fix.
            self._position_valid = False
        self._spare_imu_seen |= spare_imu(frame.redundancy)

    def _go_silent(self) -> None:
        """No frames: what the device says next may come from a rebooted unit."""
        self._streaming_since = None
        for _, floor in self._floors:
            floor.restart()
        self._position_valid = False
        self._gps_trusted = False
        self._time_ms = self._time_ss = None

    # -----------------------------------------------------------------------------------------
    # Periodic

    def tick(self, now: float, unix_now: float, connected: bool, stats: DecoderStats) -> Output:
        """The periodic messages due at ``now``, and STATUSTEXTs for link changes.

        Any moment will do: a tick that comes for something else (a calibration poll, a change
        of the serial port) sends no periodic message before its slot."""
        out: list[Message] = []
        self._now = now
        last = self._last_frame_at
        if last is not None and now - last >= RATE_IDLE:
            self._rate.idle()
        watch = self.watch
        if watch.tick(now, connected, last, out):
            self._go_silent()
        events: list[object] = watch.take()
        if self._floors and self._frame is not None and not watch.silent:
            self._look_at_floors(now, out, events)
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
        return Output(out, events=events)

    def _look_at_floors(self, now: float, out: list[Message], events: list[object]) -> None:
        """A per-frame stream goes at most with every frame: a STATUSTEXT and a log line when
        the frames come too seldom for one that needs them (GPS_INPUT: ArduPilot calls its GPS
        unhealthy), and when they are enough again."""
        for stream, floor in self._floors:
            if not self.rate(stream.name):  # off: nothing to say of it
                floor.restart()
                continue
            hz = floor.look(now, self.watch.frames, stream.frames_needed_hz)
            if hz is None:
                continue
            name, need = stream.message, stream.min_hz
            if floor.short:
                out.append(statustext(f"NAV: {hz:.1f} frames/s, {name} needs {need:g} Hz", WARNING))
                events.append(
                    LineNote(
                        f"the unit sends {hz:.1f} frames/s and {name} goes at most with every "
                        f"frame: below the {need:g} Hz ArduPilot needs of a GPS; set the unit "
                        f"to {stream.default:g} Hz or more",
                        warning=True,
                    )
                )
            else:
                # The window may span the change: its rate says little, so the text has none.
                out.append(statustext(f"NAV: frames often enough for {name}", NOTICE))
                events.append(LineNote(f"the unit sends frames often enough for {name} again"))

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
        change of rate or timeout. That is the earliest periodic slot, or what the link waits
        for (core/arrivals.py) if sooner."""
        due = math.inf
        for scheduled in self._periodic:
            slot = scheduled.limiter.next_due(now)
            if slot is not None and slot < due:
                due = slot
        if due < self._periodic_floor:
            due = self._periodic_floor
        due = min(due, self.watch.silence.next_due(self._last_frame_at))
        return None if due == math.inf else due

    def system_status(self) -> int:
        """HEARTBEAT.system_status, from the device's state (core/device_watch.py)."""
        return self.watch.system_status()

    def sensor_health(self) -> int:
        """SYS_STATUS's healthy sensors, from the device's state (core/device_watch.py)."""
        return self.watch.sensor_health()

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
        if pending is not None:
            self._time_pending = None
            self._gps_clock.read(*pending)

    def unix_usec(self) -> int:
        """The current UTC UNIX time in µs from the GPS clock, or 0 while it is not known."""
        self._resolve_pending_time()
        return self._gps_clock.unix_usec(self._now)

    # -----------------------------------------------------------------------------------------
    # For others

    def state(self) -> DeviceState:
        """The last known state of the device (core/state.py), for every reader."""
        self._resolve_pending_time()
        frame = self._frame
        ahrs: str | None = None
        if frame is not None:
            ahrs = AHRS_NAMES[ahrs_class(frame.state)]
        return DeviceState(
            silent=self.watch.silent or frame is None,  # a device never heard is silent too
            silent_timeout=self.watch.silence.silent_timeout,
            frames=self.watch.frames,
            last_frame_at=self._last_frame_at,
            frame_rate_hz=self._rate.hz,
            fix_type=self._fix if frame is not None else None,
            satellites=frame.satellite_num if frame is not None else None,
            ahrs=ahrs,
            position_valid=self._position_valid,
            home_alt=self.home_alt,
            gps_time_known=self._gps_clock.known,
            attitude_base=self._base_in_use() if frame is not None else None,
            attitude_wanted=self.attitude_base,
            streaming_since=self._streaming_since,
            spare_imu_seen=self._spare_imu_seen,
        )

    def _base_in_use(self) -> str:
        """The base ATTITUDE reported for the latest frame: the one asked for, or the primary
        while the frames carry no vertical attitude."""
        vertical = self._vertical
        return ATTITUDE_BASE_PRIMARY if vertical is None else vertical.in_use
