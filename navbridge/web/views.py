"""The JSON the web console's page gets (docs/web.md, "The state object"), made from the state
snapshot (core/state.py), the latest frame and MQTT's own payload builders (mqtt/payloads.py):
the page and MQTT can never disagree, they are the same functions. Pure: no I/O, no clock.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from navbridge import __version__
from navbridge.core import unit as core_unit
from navbridge.core.state import Snapshot
from navbridge.core.streams import STREAMS
from navbridge.mavlink.gpstime import nav_gps_time
from navbridge.mqtt.payloads import frame_length, magcal_payload, nav_payload, snapshot_status
from navbridge.nav.frames import NAV_LAYOUT, NavFrame
from navbridge.nav.names import AHRS_NAMES, FIX_BY_STATUS, REDUNDANCY, STATE_AHRS_MASK

CAPTURE_SUFFIXES = (".navcap", ".capture")
SPHERE_SECTIONS = 80  # the unit's completion mask: 10 bytes, a bit per section of the sphere


@dataclass(frozen=True, slots=True)
class Console:
    """What the web console adds of its own: who it is, what it records, who is watching."""

    device_id: str
    versions: Mapping[str, Any]
    uptime: float
    last_command: Mapping[str, Any] | None
    recording: Mapping[str, str | None]
    clients: int
    dropped: int  # states and events dropped, oldest first, for pages that read too slowly
    commands_refused: int  # over the commands' limit (429)
    log: Sequence[str]
    read_only: bool
    login_required: bool
    tile_url: str | None


def state(snapshot: Snapshot, frame: NavFrame | None, unix_now: float, console: Console) -> dict:
    """The state object, without ``logged_in`` (per page: :func:`for_page`)."""
    return {
        "type": "state",
        "nav": nav(snapshot, frame, unix_now),
        "words": words(frame),
        "fields": fields(frame),
        "status": snapshot_status(
            snapshot,
            frame,
            device_id=console.device_id,
            versions=console.versions,
            unix_now=unix_now,
            uptime=console.uptime,
        ),
        "calibration": calibration(snapshot, unix_now, console.last_command),
        "bridge": bridge(snapshot, console),
        "unit": unit(snapshot, frame),
        "log": list(console.log),
        "read_only": console.read_only,
        "login_required": console.login_required,
        "tile_url": console.tile_url,
    }


# ---------------------------------------------------------------------------------------------
# The unit card (docs/web.md, "The unit"): what the core knows of the unit, in one place.


def unit(snapshot: Snapshot, frame: NavFrame | None) -> dict[str, Any] | None:
    """The unit's model, firmware and options (core/unit.py), how long it has streamed, and
    its frame rate beside the fastest rate a per-frame message is set to; None before a frame."""
    if frame is None:
        return None
    device = snapshot.device
    length = frame_length(frame)
    compasses = core_unit.compass_count(snapshot.calibration.detail.get("device"))
    name, told_by = core_unit.model(device.spare_imu_seen, compasses)
    since = device.streaming_since
    streaming = None if since is None or device.silent else round(snapshot.now - since, 3)
    return {
        "model": name,
        "model_told_by": told_by,
        "frame_length": length,
        "firmware": core_unit.firmware(length),
        "options": core_unit.options(frame, length),
        "streaming_for": streaming,
        "frame_rate_hz": device.frame_rate_hz,
        "fastest_rate": fastest_rate(snapshot.rates),
    }


def fastest_rate(rates: Mapping[str, float]) -> dict[str, Any] | None:
    """The per-frame message set fastest in Hz (one set to "frame" goes with every frame, so
    asks nothing of the unit): ``{"key", "hz"}``, or None when none has a rate in Hz."""
    best: tuple[float, str] | None = None
    for stream in STREAMS:
        hz = rates.get(stream.param)
        if stream.per_frame and hz is not None and hz > 0 and (best is None or hz > best[0]):
            best = (hz, stream.name)
    return None if best is None else {"key": best[1], "hz": best[0]}


def for_page(state: dict, logged_in: bool) -> dict:
    return {**state, "logged_in": logged_in}


def nav(snapshot: Snapshot, frame: NavFrame | None, unix_now: float) -> dict | None:
    """MQTT's nav payload of the latest frame, stamped when it arrived."""
    if frame is None:
        return None
    age = snapshot.last_frame_age
    received = unix_now - (age or 0.0)
    valid = snapshot.device.position_valid
    gps_time = nav_gps_time(frame, received) if valid else None
    return nav_payload(frame, received, gps_time, valid)


def fields(frame: NavFrame | None) -> list[list[str]]:
    """The latest frame's fields as its layout declares them (nav/frames.py), [name, unit] in
    wire order, those of its length only: the page's raw view takes each value from ``nav``."""
    if frame is None:
        return []
    length = frame_length(frame)
    return [[f.name, f.spec.unit] for f in NAV_LAYOUT.fields_for(length)]


def words(frame: NavFrame | None) -> dict[str, str | None]:
    """The decoded values as people read them (nav/names.py's labels; MQTT has the keys)."""
    if frame is None:
        return {}
    fix = FIX_BY_STATUS.get(frame.gps_status)
    out: dict[str, str | None] = {
        "gps_fix": None if fix is None else fix.label,
        "ahrs": AHRS_NAMES.get(frame.state & STATE_AHRS_MASK),
    }
    for selection in REDUNDANCY:
        source = selection.source(frame.redundancy)
        out[selection.key] = None if source is None else source.label
    return out


def sections_done(mask_hex: str | None) -> int:
    """How many of the sphere's 80 sections the unit's completion mask (hex) says are covered."""
    if not mask_hex:
        return 0
    return min(bin(int(mask_hex, 16)).count("1"), SPHERE_SECTIONS)


def calibration(
    snapshot: Snapshot, unix_now: float, last_command: Mapping[str, Any] | None
) -> dict[str, Any]:
    """MQTT's magcal payload, each compass with the sphere's coverage added: ``mask`` (the 80
    sections' bits as hex), ``sections`` (how many are done) and ``direction``."""
    detail = snapshot.calibration.detail
    payload = magcal_payload(detail, unix_now, last_command)
    by_id = {c.get("id"): c for c in detail.get("compasses") or ()}
    for compass in payload["compasses"]:
        summary = by_id.get(compass["id"], {})
        mask = summary.get("completion_mask")
        compass["mask"] = mask
        compass["sections"] = sections_done(mask)
        compass["direction"] = summary.get("direction")
    return payload


def bridge(snapshot: Snapshot, console: Console) -> dict[str, Any]:
    serial = snapshot.serial
    return {
        "serial": {"port": serial.port, "baud": serial.baud, "connected": serial.connected},
        "endpoints": [
            {
                "name": ep.name,
                "peers": list(ep.addresses),
                "datagrams_out": ep.datagrams_out,
                "send_errors": ep.send_errors,
            }
            for ep in snapshot.endpoints
        ],
        "rates": dict(snapshot.rates),
        "rate_keys": rate_keys(snapshot.rates),
        "mqtt": None if snapshot.mqtt is None else {"connected": snapshot.mqtt.connected},
        "signing": snapshot.signing,
        "uptime": round(console.uptime, 3),
        "version": __version__,
        "recording": dict(console.recording),
        "web": {
            "clients": console.clients,
            "dropped": console.dropped,
            "commands_refused": console.commands_refused,
        },
        "loop": None
        if snapshot.loop is None
        else {
            "lag": snapshot.loop.lag,
            "lag_max": snapshot.loop.lag_max,
            "wakeups": snapshot.loop.wakeups,
        },
    }


def rate_keys(rates: Mapping[str, float]) -> dict[str, str]:
    """Each rate parameter's key in [mavlink.rates] (the stream table's name): the page shows
    the file's words, ``attitude`` for ``RATE_ATTITUDE``."""
    return {s.param: s.name for s in STREAMS if s.param in rates}


def recordings(entries: Iterable[tuple[str, int, float]]) -> list[dict[str, Any]]:
    """``GET /api/recordings``: (name, size, modified UNIX time) of each file, newest first."""
    out: list[dict[str, Any]] = [
        {"name": name, "size": size, "kind": kind_of(name), "modified": modified}
        for name, size, modified in entries
        if kind_of(name) is not None
    ]
    out.sort(key=lambda r: (-r["modified"], r["name"]))
    return out


def kind_of(name: str) -> str | None:
    """A recording's kind by its suffix: "capture", "tlog", or None (not a recording). A capture
    is a ``.navcap``, as the CLI's; ``.capture`` is the name the page gave them before."""
    if name.endswith(CAPTURE_SUFFIXES):
        return "capture"
    if name.endswith(".tlog"):
        return "tlog"
    return None


def made_name(capture: str, kind: str) -> str:
    """The name a capture's CSV, GPX or KML downloads as: its stem and ``.csv`` (``kind``), as
    ``navbridge decode -o`` names it."""
    for suffix in CAPTURE_SUFFIXES:
        if capture.endswith(suffix):
            return f"{capture.removesuffix(suffix)}.{kind}"
    return f"{capture}.{kind}"
