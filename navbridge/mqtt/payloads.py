"""The JSON published on MQTT: pydantic models (for the schema) and pure builders (for speed).

The builders return plain dicts ready for ``json.dumps``; the models describe exactly those
dicts, and the tests validate every built payload against its model. Building goes through
plain code rather than model instances because a nav payload may be built for every frame.

NavPayload is derived from ``NAV_LAYOUT``: every layout field appears under its NAV name, in the
unit the layout declares (the frame is already SI: rad, rad/s, m, m/s, m/s², °C; lat/lon in
degrees), so a field added to the layout appears here without an edit. Numbers are rounded to
what the wire carries (a float32 holds about 7 significant digits; a 0.01 m integer two
decimals; lat/lon 1e-7 degrees), so consumers see 0.05 rather than 0.05000000074505806. JSON has
no NaN or infinity: such values are null. After the NAV fields come the decoded ones: the state
and health bits, the redundancy selections, the fix name, the GPS time, the host time.
"""

from __future__ import annotations

import math
import platform
from collections.abc import Iterable, Mapping
from datetime import UTC, datetime, timedelta
from importlib import metadata
from typing import TYPE_CHECKING, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, create_model

from navbridge import __version__
from navbridge.core.state import CalibrationCommand, Snapshot
from navbridge.mavlink.dialect import mavlink
from navbridge.mavlink.gpstime import GpsTime
from navbridge.mqtt.commands import ACTION_OF
from navbridge.nav.frames import (
    NAV_FRAME_ID,
    NAV_LAYOUT,
    NAV_LENGTH_DEFAULT,
    NAV_LENGTH_FULL,
    NAV_LENGTH_LEGACY,
    NavFrame,
)
from navbridge.nav.layout import LayoutField
from navbridge.nav.names import (
    AHRS_NAMES,
    FAULTS,
    FIX_BY_STATUS,
    FIXES,
    REDUNDANCY,
    STATE_AHRS_MASK,
    STATE_COMPASS_NEEDS_CAL,
)

# ---------------------------------------------------------------------------------------------
# Names of the decoded values


def _one_of(values: Iterable[str]) -> Any:
    """The type (and JSON Schema enum) of a value that is one of ``values``, from nav/names."""
    return Literal[tuple(values)]


if TYPE_CHECKING:  # a Literal built at run time is a str to the checker
    AhrsName = str
    FixName = str
else:
    AhrsName = _one_of(AHRS_NAMES.values())
    FixName = _one_of(f.key for f in FIXES)


# ---------------------------------------------------------------------------------------------
# nav


class _Payload(BaseModel):
    # Titles are the field names themselves: the schema documents JSON keys, not prose.
    model_config = ConfigDict(extra="forbid", field_title_generator=lambda name, _: name)


def _unit_note(f: LayoutField) -> str:
    unit = f.spec.unit
    doc = f.spec.doc or f.name
    if f.spec.since:
        doc += f" (null in frames shorter than {f.spec.since} bytes)"
    return f"{doc} [{unit}]" if unit else doc


def _is_float(f: LayoutField) -> bool:
    return f.spec.wire == "F32" or f.spec.scale != 1.0


def _layout_field(f: LayoutField) -> tuple[Any, Any]:
    # F32 values can be NaN/inf on the wire, which JSON carries as null.
    nullable = f.spec.wire == "F32" or bool(f.spec.since)
    base: Any = float if _is_float(f) else int
    kind = base | None if nullable else base
    extra: dict[str, Any] | None = {"unit": f.spec.unit} if f.spec.unit else None
    return kind, Field(description=_unit_note(f), json_schema_extra=extra)


_DECODED_FIELDS: dict[str, tuple[Any, Any]] = {
    "ahrs": (AhrsName | None, Field(description="state bits 0-2 by name; null if undocumented")),
    "compass_needs_calibration": (bool, Field(description="state bit 3")),
    **{f.key: (bool, Field(description=f"state bit {f.bit.bit_length() - 1}")) for f in FAULTS},
    **{
        s.key: (
            _one_of(source.key for source in s.sources) | None,
            Field(description=f"redundancy bits {s.shift}-{s.shift + 1}"),
        )
        for s in REDUNDANCY
    },
    "gps_fix": (FixName | None, Field(description="gps_status by name; null if undocumented")),
    "position_valid": (
        bool,
        Field(
            description="lat/lon are a position: the device has reported a 2D or better fix "
            "since the bridge started, the device resumed or its AHRS re-initialised (the "
            "same rule as MAVLink's GLOBAL_POSITION_INT); before that they are INS values only"
        ),
    ),
    "frame_length": (
        int,
        Field(description="the frame's length N in bytes (116, 122 or 134): its firmware"),
    ),
    "gps_time": (
        str | None,
        Field(
            description="GPS time of the frame as ISO 8601 UTC (week resolved against the host "
            "clock, GPS-UTC leap seconds removed); null until a fix has been seen, or when the "
            "frame carries no week (116-byte frames)"
        ),
    ),
    "host_time": (str, Field(description="when the bridge received the frame, ISO 8601 UTC")),
}

_clash = set(_DECODED_FIELDS) & set(NAV_LAYOUT.names)
assert not _clash, f"decoded nav payload fields clash with NAV field names: {_clash}"

_NAV_FIELDS: dict[str, Any] = {
    **{f.name: _layout_field(f) for f in NAV_LAYOUT.fields},
    **_DECODED_FIELDS,
}
NavPayload: type[BaseModel] = create_model(
    "NavPayload",
    __base__=_Payload,
    __doc__="Topic <prefix>/<device_id>/nav: one decoded 0xD1 frame.",
    **_NAV_FIELDS,
)


def _rounder(f: LayoutField) -> tuple[str, int]:
    """How a field's value is made JSON-ready: ("int", 0), ("sig", digits) or ("dec", places)."""
    if not _is_float(f):
        return ("int", 0)
    scale = f.spec.scale
    places = -math.log10(scale) if scale < 1.0 else 0.0
    if f.spec.wire != "F32" and places > 0 and abs(places - round(places)) < 1e-9:
        # An integer on the wire in steps of 10^-k: exactly k decimals.
        return ("dec", round(places))
    # float32 on the wire (or an integer in irrational steps, like 0.1 degree in rad):
    # 7 significant digits, all a float32 holds.
    return ("sig", 7)


_PLAN: tuple[tuple[str, str, int], ...] = tuple((f.name, *_rounder(f)) for f in NAV_LAYOUT.fields)


def json_float(value: float | None, digits: int = 7) -> float | None:
    """``value`` with ``digits`` significant digits; None for None, NaN and ±inf."""
    if value is None or not -math.inf < value < math.inf:
        return None
    return float(f"{value:.{digits}g}")


def iso_utc(unix: float) -> str:
    """A UNIX time (s) as ISO 8601 UTC with milliseconds: 2026-12-12T10:03:46.123Z."""
    return _iso(datetime.fromtimestamp(unix, UTC))


def iso_utc_usec(unix_usec: int) -> str:
    """As :func:`iso_utc`, from exact integer microseconds."""
    return _iso(_UNIX_EPOCH + timedelta(microseconds=unix_usec))


_UNIX_EPOCH = datetime(1970, 1, 1, tzinfo=UTC)


def _iso(t: datetime) -> str:
    return t.isoformat(timespec="milliseconds").replace("+00:00", "Z")


def frame_length(frame: NavFrame) -> int:
    """The length of the frame ``frame`` was decoded from (fields of later firmware are None)."""
    if frame.pitch2 is not None:
        return NAV_LENGTH_FULL
    if frame.gps_week is not None:
        return NAV_LENGTH_DEFAULT
    return NAV_LENGTH_LEGACY


def nav_payload(
    frame: NavFrame, unix_now: float, gps_time: GpsTime | None, position_valid: bool
) -> dict[str, Any]:
    """The ``nav`` JSON of ``frame``, received at UNIX time ``unix_now``.

    ``gps_time``: the frame's GPS time resolved by the caller (``gpstime.frame_gps_time``), or
    None when it is not to be trusted; ``position_valid``: whether lat/lon are a position.
    """
    out: dict[str, Any] = {}
    for name, how, digits in _PLAN:
        value = getattr(frame, name)
        if value is None or how == "int":
            out[name] = value
        elif not -math.inf < value < math.inf:
            out[name] = None
        elif how == "dec":
            out[name] = round(value, digits)
        else:
            out[name] = float(f"{value:.{digits}g}")
    state = frame.state
    red = frame.redundancy
    out["ahrs"] = ahrs_name(state)
    out["compass_needs_calibration"] = bool(state & STATE_COMPASS_NEEDS_CAL)
    for fault in FAULTS:
        out[fault.key] = bool(state & fault.bit)
    for selection in REDUNDANCY:
        source = selection.source(red)
        out[selection.key] = None if source is None else source.key
    out["gps_fix"] = fix_name(frame.gps_status)
    out["position_valid"] = position_valid
    out["frame_length"] = frame_length(frame)
    out["gps_time"] = None if gps_time is None else iso_utc_usec(gps_time.unix_usec)
    out["host_time"] = iso_utc(unix_now)
    return out


# ---------------------------------------------------------------------------------------------
# status


class Versions(_Payload):
    navbridge: str
    python: str
    aiomqtt: str | None = Field(description="null if its version cannot be read")


class DeviceStatus(_Payload):
    connected: bool = Field(description="the serial port is open")
    silent: bool = Field(
        description="no frame for the silent timeout in force (device.silent_timeout, or"
        " DEV_SILENT_TMO as a ground station set it) (or none yet), as in HEARTBEAT"
    )
    last_frame_age: float | None = Field(description="seconds since the last frame [s]")
    frame_rate_hz: float | None = Field(
        description="0xD1 frames per second over the latest second of frames (0 when none)"
    )
    frame_length: int | None = Field(description="N of the last 0xD1 frame (116, 122 or 134)")
    gps_fix: FixName | None
    satellites: int | None
    ahrs: AhrsName | None


class Counters(_Payload):
    """The decoder's counters since the daemon started (never reset)."""

    bytes_received: int
    bytes_skipped: int = Field(description="noise, false headers, rejected frames")
    frames_decoded: int
    nav_frames: int = Field(description="0xD1 frames decoded")
    frames_dropped: int = Field(description="bad_checksum + bad_length + unknown_id")
    bad_checksum: int
    bad_length: int
    unknown_id: int
    odd_length: int = Field(description="decoded, but of an undocumented length")


class MqttCounters(_Payload):
    published: int = Field(description="messages handed to the broker since the daemon started")
    dropped: int = Field(description="nav messages dropped, oldest first, as the queue was full")
    queued: int = Field(description="nav messages waiting for the broker")
    connects: int = Field(description="successful connections to the broker")
    commands_refused: int = Field(
        description="messages on cmd/magcal dropped unread, over the commands' rate limit"
    )


class StatusPayload(_Payload):
    """Topic <prefix>/<device_id>/status, retained. The last will (and a clean stop) publish
    ``{"online": false, ...}`` with every live field null."""

    online: bool
    device_id: str
    versions: Versions
    time: str | None = Field(description="when this status was made, ISO 8601 UTC")
    uptime: float | None = Field(description="seconds since the daemon started [s]")
    device: DeviceStatus | None
    counters: Counters | None
    mqtt: MqttCounters | None


def versions() -> dict[str, Any]:
    try:
        aiomqtt = metadata.version("aiomqtt")
    except metadata.PackageNotFoundError:
        aiomqtt = None
    return {"navbridge": __version__, "python": platform.python_version(), "aiomqtt": aiomqtt}


def offline_payload(device_id: str, versions: Mapping[str, Any]) -> dict[str, Any]:
    """The status that says the bridge is gone: the last will, and the last word of a stop."""
    return {
        "online": False,
        "device_id": device_id,
        "versions": dict(versions),
        "time": None,
        "uptime": None,
        "device": None,
        "counters": None,
        "mqtt": None,
    }


def status_payload(
    *,
    device_id: str,
    versions: Mapping[str, Any],
    unix_now: float,
    uptime: float,
    device: Mapping[str, Any],
    counters: Mapping[str, int],
    mqtt: Mapping[str, int] | None,
) -> dict[str, Any]:
    """The ``status`` JSON of a running bridge."""
    dev = dict(device)
    for key in ("last_frame_age", "frame_rate_hz"):
        value = json_float(dev.get(key))
        dev[key] = None if value is None else round(value, 3)
    return {
        "online": True,
        "device_id": device_id,
        "versions": dict(versions),
        "time": iso_utc(unix_now),
        "uptime": round(uptime, 3),
        "device": dev,
        "counters": dict(counters),
        "mqtt": None if mqtt is None else dict(mqtt),
    }


def snapshot_status(
    snapshot: Snapshot,
    frame: NavFrame | None,
    *,
    device_id: str,
    versions: Mapping[str, Any],
    unix_now: float,
    uptime: float,
) -> dict[str, Any]:
    """The ``status`` JSON of the state ``snapshot`` and the latest frame (MQTT's and the web
    console's; the ``mqtt`` counters are null without MQTT)."""
    stats = snapshot.decoder
    device = snapshot.device
    mqtt = snapshot.mqtt
    return status_payload(
        device_id=device_id,
        versions=versions,
        unix_now=unix_now,
        uptime=uptime,
        device={
            "connected": snapshot.serial.connected,
            "silent": device.silent,
            "last_frame_age": snapshot.last_frame_age,
            "frame_rate_hz": device.frame_rate_hz,
            "frame_length": None if frame is None else frame_length(frame),
            "gps_fix": None if frame is None else fix_name(frame.gps_status),
            "satellites": None if frame is None else frame.satellite_num,
            "ahrs": None if frame is None else ahrs_name(frame.state),
        },
        counters={
            "bytes_received": stats.bytes_received,
            "bytes_skipped": stats.bytes_skipped,
            "frames_decoded": stats.frames_decoded,
            "nav_frames": stats.frames.get(NAV_FRAME_ID, 0),
            "frames_dropped": stats.frames_dropped,
            "bad_checksum": stats.bad_checksum,
            "bad_length": stats.bad_length,
            "unknown_id": stats.unknown_id,
            "odd_length": stats.odd_length,
        },
        mqtt=None
        if mqtt is None
        else {
            "published": mqtt.published,
            "dropped": mqtt.dropped,
            "queued": mqtt.queued,
            "connects": mqtt.connects,
            "commands_refused": mqtt.commands_refused,
        },
    )


def fix_name(gps_status: int | None) -> str | None:
    fix = None if gps_status is None else FIX_BY_STATUS.get(gps_status)
    return None if fix is None else fix.key


def ahrs_name(state: int | None) -> str | None:
    return None if state is None else AHRS_NAMES.get(state & STATE_AHRS_MASK)


# ---------------------------------------------------------------------------------------------
# magcal

MagCalState = Literal["idle", "waiting", "running", "success", "failed", "cancelled"]
MagCalActionName = Literal["start", "cancel", "accept"]


class CompassProgress(_Payload):
    id: int = Field(description="compass index 0-2, as MAVLink's compass_id")
    status: str | None = Field(
        description="the device's cal_status by MAVLink MAG_CAL_STATUS name (not_started, "
        "waiting_to_start, running_step_one, running_step_two, success, failed...)"
    )
    completion_pct: int | None = Field(description="percent complete [%]")
    attempt: int | None
    result: Literal["success", "failed"] | None = Field(description="this attempt's outcome")
    saved: bool


class CompassReport(_Payload):
    compass_id: int
    cal_status: str | None = Field(description="final MAG_CAL_STATUS name")
    autosaved: bool


class CommandResult(_Payload):
    action: MagCalActionName
    result: str = Field(description="MAV_RESULT name: accepted, denied, temporarily_rejected...")
    source: Literal["mqtt", "mavlink", "web"]
    time: str = Field(description="ISO 8601 UTC")


class MagCalPayload(_Payload):
    """Topic <prefix>/<device_id>/magcal, retained: the compass calibration as it stands,
    published when it changes (progress, results, commands from MQTT or MAVLink)."""

    time: str = Field(description="when this snapshot was made, ISO 8601 UTC")
    state: MagCalState | str
    mask: int | None = Field(description="bitmask of the compasses being calibrated")
    retry: bool | None
    autosave: bool | None
    attempt: int
    awaiting_accept: bool = Field(description="a successful result waits for accept")
    saved: bool
    compasses: list[CompassProgress]
    reports: list[CompassReport] = Field(description="the latest result of each compass, ever")
    last_command: CommandResult | None = Field(description="the latest MAG_CAL command")


def mav_result_name(result: int) -> str:
    entry = mavlink.enums["MAV_RESULT"].get(result)
    return entry.name.removeprefix("MAV_RESULT_").lower() if entry else str(result)


def mag_cal_status_name(status: int | None) -> str | None:
    if status is None:
        return None
    entry = mavlink.enums["MAG_CAL_STATUS"].get(status)
    return entry.name.removeprefix("MAG_CAL_").lower() if entry else None


def command_result(action: str, result: int, source: str, unix_now: float) -> dict[str, Any]:
    return {
        "action": action,
        "result": mav_result_name(result),
        "source": source,
        "time": iso_utc(unix_now),
    }


def last_command(command: CalibrationCommand, unix_now: float) -> dict[str, Any] | None:
    """The magcal payload's ``last_command`` for a MAG_CAL command and its answer; None for
    any other command."""
    action = ACTION_OF.get(command.command)
    if action is None:
        return None
    return command_result(action, command.result, command.source, unix_now)


def magcal_payload(
    summary: Mapping[str, Any], unix_now: float, last_command: Mapping[str, Any] | None
) -> dict[str, Any]:
    """The ``magcal`` JSON from ``MagCalMachine.summary``."""
    compasses = [
        {
            "id": c.get("id"),
            "status": c.get("status_name"),
            "completion_pct": c.get("pct"),
            "attempt": c.get("attempt"),
            "result": c.get("result"),
            "saved": bool(c.get("saved")),
        }
        for c in summary.get("compasses") or ()
    ]
    reports = [
        {
            "compass_id": r.get("compass_id"),
            "cal_status": mag_cal_status_name(r.get("cal_status")),
            "autosaved": bool(r.get("autosaved")),
        }
        for r in summary.get("reports") or ()
    ]
    return {
        "time": iso_utc(unix_now),
        "state": summary.get("state", "idle"),
        "mask": summary.get("mask"),
        "retry": summary.get("retry"),
        "autosave": summary.get("autosave"),
        "attempt": summary.get("attempt", 0),
        "awaiting_accept": bool(summary.get("awaiting_accept")),
        "saved": bool(summary.get("saved")),
        "compasses": compasses,
        "reports": reports,
        "last_command": None if last_command is None else dict(last_command),
    }


PAYLOADS: dict[str, type[BaseModel]] = {
    "nav": NavPayload,
    "status": StatusPayload,
    "magcal": MagCalPayload,
}
"""The payload model of each topic under <prefix>/<device_id>/."""
