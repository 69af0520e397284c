"""The device's state, once: frozen snapshots for every reader, the events of its changes and
the frames, as the observers get them.

MAVLink (the translator), MQTT, the metrics, systemd's STATUS= and the journal all read the same
:class:`Snapshot` and the same events; none works out silence, rates or the fix for itself. The
translator decides silence (with the timeout in force, DEV_SILENT_TMO included) and measures the
frame rate; the snapshot only carries what it decided. The events are made where the changes are
found, as they come (core/device_watch.py, core/magcal.py). No I/O and no clock: the daemon
builds a snapshot with its ``now`` (:class:`StateView`).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any, Protocol

from navbridge.nav.frames import NavFrame

# What the device is doing, in one word: the port not open, open but nothing heard, frames
# arriving, frames stopped.
WAITING = "waiting"
OPEN = "open"
STREAMING = "streaming"
SILENT = "silent"


@dataclass(frozen=True, slots=True)
class SerialState:
    """The serial port."""

    port: str
    baud: int
    connected: bool


@dataclass(frozen=True, slots=True)
class DeviceState:
    """What the frames said and what the translator concluded from them."""

    silent: bool  # no frame for silent_timeout, or none ever
    silent_timeout: float  # the timeout in force: the file's, or a ground station's
    frames: int  # NAV frames translated
    last_frame_at: float | None
    frame_rate_hz: float  # 0 until a window of frames has been measured
    fix_type: int | None  # GPS_FIX_TYPE; None before the first frame
    satellites: int | None
    ahrs: str | None  # initialising, normal, error
    position_valid: bool  # lat/lon are a position (the translator's rule)
    home_alt: float | None
    gps_time_known: bool
    attitude_base: str | None  # the base ATTITUDE reports (None before the first frame)
    attitude_wanted: str  # the base asked for
    streaming_since: float | None = None  # the first frame after the latest silence
    spare_imu_seen: bool = False  # the redundancy byte has named internal #2 (core/unit.py)

    def last_frame_age(self, now: float) -> float | None:
        last = self.last_frame_at
        return None if last is None else max(now - last, 0.0)


@dataclass(frozen=True, slots=True)
class DecoderCounts:
    bytes_received: int
    bytes_skipped: int
    frames_decoded: int
    frames: Mapping[int, int]  # decoded, by frame id
    frames_dropped: int
    bad_checksum: int
    bad_length: int
    unknown_id: int
    odd_length: int


@dataclass(frozen=True, slots=True)
class MavlinkCounts:
    sent: Mapping[str, int]  # messages sent, by type
    pack_errors: int
    datagrams_in: int
    messages_in: int
    bad_in: int
    commands: int
    unsupported: int
    not_for_us: int
    denied: int
    requests_dropped: int


@dataclass(frozen=True, slots=True)
class EndpointState:
    name: str
    datagrams_out: int
    send_errors: int
    peers: int
    peers_dropped: int
    addresses: tuple[str, ...] = ()  # the peers sent to now, "host:port" ("path:baud") each
    too_slow: int = 0  # connections closed for not reading (tcp, tcpin)


@dataclass(frozen=True, slots=True)
class CalibrationState:
    state: str  # the MagCalMachine's State value
    detail: Mapping[str, Any]  # MagCalMachine.summary: plain JSON values


@dataclass(frozen=True, slots=True)
class MqttCounts:
    connected: bool
    published: int
    dropped: int
    queued: int
    connects: int
    commands_refused: int


@dataclass(frozen=True, slots=True)
class LoopState:
    """How long the daemon's event loop was held (measured by adapters/loop_lag.py): its longest
    pass of callbacks between two looks at its file descriptors, in seconds."""

    lag: float  # the longest in the last 10 to 20 s
    lag_max: float  # the longest since the daemon was up
    wakeups: int  # the polls that returned since the loop started: its wake-ups


@dataclass(frozen=True, slots=True)
class Snapshot:
    """The whole state at ``now`` (the daemon's monotonic clock)."""

    now: float
    serial: SerialState
    device: DeviceState
    decoder: DecoderCounts
    mavlink: MavlinkCounts
    endpoints: tuple[EndpointState, ...]
    calibration: CalibrationState
    mqtt: MqttCounts | None
    signing: bool = False  # MAVLink 2 signing is on
    # Each RATE_* parameter's value (Hz; -1 with every frame), in the stream table's order.
    rates: Mapping[str, float] = field(default_factory=lambda: MappingProxyType({}))
    loop: LoopState | None = None  # None when the loop is not measured

    @property
    def activity(self) -> str:
        """WAITING, OPEN, STREAMING or SILENT."""
        if not self.serial.connected:
            return WAITING
        if self.device.frames == 0:
            return OPEN
        return SILENT if self.device.silent else STREAMING

    @property
    def last_frame_age(self) -> float | None:
        return self.device.last_frame_age(self.now)


class StateView(Protocol):
    """What an observer is given: the state as of now, read-only."""

    def snapshot(self) -> Snapshot: ...


# -- events --------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class ActivityChanged:
    """The port opened or was lost, the first frame came, the device fell silent or spoke
    again: at the frame or tick that found it."""

    before: str
    after: str  # WAITING, OPEN, STREAMING, SILENT
    device: DeviceState  # as of the change


@dataclass(frozen=True, slots=True)
class FixChanged:
    """A frame's fix (gps_status) differs from the frame's before it."""

    before: int | None
    after: int
    satellites: int | None


@dataclass(frozen=True, slots=True)
class AttitudeBaseChanged:
    """The base ATTITUDE reports a frame in, or the base asked for, differs from the frame's
    before it (``before`` None: the first frame, or a new choice)."""

    before: str | None
    after: str  # the base ATTITUDE reports now
    wanted: str  # the base asked for


@dataclass(frozen=True, slots=True)
class DeviceNews:
    """What a frame's state or redundancy byte says changed on the unit (a sensor fault, a
    redundancy switch, the AHRS, the compass's need of calibration): the STATUSTEXT
    ``NAV: {text}`` of MAV_SEVERITY ``severity`` goes with it (core/device_status.py)."""

    text: str
    severity: int


@dataclass(frozen=True, slots=True)
class CalibrationCommand:
    """A MAG_CAL command and its MAV_RESULT, from ``source`` ("mavlink", "mqtt")."""

    command: int
    result: int
    source: str


@dataclass(frozen=True, slots=True)
class CalibrationChanged:
    """The calibration moved (state, progress, a report, a command): from the MagCalMachine."""

    state: str
    command: CalibrationCommand | None = None


# A NavFrame after MAVLink's work on it, for the observers that want the frames (MQTT, the web
# console), with whether its lat/lon are a position (the translator's rule, so MQTT and MAVLink
# agree). A plain pair: one is made per frame.
TranslatedFrame = tuple[NavFrame, bool]


class Observer(Protocol):
    """Told the core's events as they come, and the frames of each read (with the read's
    ``now`` and ``unix_now``) after MAVLink's work on them; ``on_frames`` does nothing in one
    that wants none."""

    def on_event(self, event: object) -> None: ...

    def on_frames(self, frames: list[TranslatedFrame], now: float, unix_now: float) -> None: ...
