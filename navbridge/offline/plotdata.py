"""What ``navbridge plot`` draws, as time series, from a capture, a raw dump or a tlog.

The plot needs the same few quantities whatever the source; this module extracts them (numpy,
no drawing) so that the figure code does not care where they came from:

- from a capture or raw dump, the decoded 0xD1 columns (``framearray``), SI units, converted to
  degrees for angles;
- from a tlog, what the bridge sent: ATTITUDE, GLOBAL_POSITION_INT, GPS_RAW_INT, ALTITUDE
  (altitude_monotonic is the barometric altitude, see mavlink-mapping.md) and VFR_HUD.

A position before the device reports a fix is no position (the bridge sends 0/0 then), so the
track is NaN (not drawn) but for frames with a 2D fix or better, and GLOBAL_POSITION_INT other
than 0/0. :func:`local_metres` turns it into metres east and north of the first fix, and
:func:`break_wraps` keeps a yaw line from being drawn across the ±180° wrap.
"""

from __future__ import annotations

import math
import os
import struct
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from navbridge.capture.navcap import Capture
from navbridge.nav.frames import NAV_FRAME_ID
from navbridge.offline.decode import timed_chunks
from navbridge.offline.framearray import locate, nav_table
from navbridge.offline.inputs import no_frames
from navbridge.sim.vehicle import radii_of_curvature

# A tlog starts with a big-endian UNIX time in µs (here: 1990 to 2100), then a MAVLink frame.
_TLOG_TIME_RANGE = (631_152_000_000_000, 4_102_444_800_000_000)
_MAVLINK_MAGIC = (0xFD, 0xFE)
FIX_2D = 2


@dataclass(slots=True)
class Series:
    """Named series: name -> (x, values); ``x`` in seconds since ``start_unix`` (or frames)."""

    source: str
    start_unix: float | None
    x_label: str = "time since start (s)"
    data: dict[str, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)

    def add(self, name: str, x: np.ndarray, values: np.ndarray) -> None:
        if len(x):
            self.data[name] = (np.asarray(x, dtype=np.float64), np.asarray(values, np.float64))

    def get(self, name: str) -> tuple[np.ndarray, np.ndarray] | None:
        return self.data.get(name)


def is_tlog(data: bytes) -> bool:
    if len(data) < 9:
        return False
    (stamp,) = struct.unpack_from(">Q", data)
    return _TLOG_TIME_RANGE[0] <= stamp <= _TLOG_TIME_RANGE[1] and data[8] in _MAVLINK_MAGIC


def _floats(column: np.ndarray) -> np.ndarray:
    # Object columns (a field some frames lack) hold None: NaN for the plot.
    if column.dtype == object:
        return np.array([np.nan if v is None else v for v in column], dtype=np.float64)
    return column.astype(np.float64)


def local_metres(lat: np.ndarray, lon: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(east, north) in metres of each position from the first finite one (NaN stays NaN).

    A flat earth tangent at the first fix, with the WGS84 radii of curvature there (as the
    simulator places its vehicle): centimetres over a few hundred metres, a fraction of a
    percent 10 km away; a track across the antimeridian stays in one piece."""
    finite = np.flatnonzero(np.isfinite(lat) & np.isfinite(lon))
    if not len(finite):
        return np.full(len(lat), np.nan), np.full(len(lat), np.nan)
    lat0, lon0 = float(lat[finite[0]]), float(lon[finite[0]])
    m_radius, n_radius = radii_of_curvature(lat0)
    dlon = (lon - lon0 + 180.0) % 360.0 - 180.0
    east = np.radians(dlon) * n_radius * math.cos(math.radians(lat0))
    return east, np.radians(lat - lat0) * m_radius


def break_wraps(x: np.ndarray, y: np.ndarray, jump: float = 180.0) -> tuple[np.ndarray, np.ndarray]:
    """``x, y`` with a NaN point between two samples more than ``jump`` apart.

    An angle in -180..180 that turns through ±180 would otherwise be drawn as a vertical line
    across the whole axis; the NaN lifts the pen there."""
    wraps = np.flatnonzero(np.abs(np.diff(y)) > jump) + 1
    return np.insert(x, wraps, np.nan), np.insert(y, wraps, np.nan)


def from_capture(capture: Capture, name: str) -> Series:
    located = locate(timed_chunks([capture]))
    columns, times = nav_table(located)
    n = len(columns["counter"])
    if not n:  # nothing to plot: said in one line, not a page of empty panels
        only = "NAV frames" if not located.stats.frames_decoded else "navigation frames (0xD1)"
        raise no_frames(name, capture.data_bytes, "plot", only)
    if times is not None:
        start = capture.unix_time(0)
        series = Series("capture", start)
        x = times - start
    else:
        series = Series("raw dump", None, x_label="frame")
        x = np.arange(n, dtype=np.float64)
    c = {k: _floats(v) for k, v in columns.items()}
    deg = 180.0 / math.pi
    for key in ("roll", "pitch", "yaw"):
        series.add(key, x, c[key] * deg)
    series.add("speed_ins", x, np.hypot(c["velocity_n"], c["velocity_e"]))
    series.add("speed_gps", x, np.hypot(c["GPS_vn"], c["GPS_ve"]))
    series.add("climb", x, -c["velocity_d"])
    series.add("alt_ins", x, c["alt"])
    series.add("alt_gps", x, c["alt_gps"])
    series.add("alt_baro", x, c["alt_baro"])
    series.add("satellites", x, c["satellite_num"])
    series.add("fix_type", x, c["gps_status"])
    fixed = c["gps_status"] >= FIX_2D
    series.add("lat", x, np.where(fixed, c["lat"], np.nan))
    series.add("lon", x, np.where(fixed, c["lon"], np.nan))
    s = located.stats
    series.notes = [
        f"{os.path.basename(name)}: {series.source}",
        f"{s.frames.get(NAV_FRAME_ID, 0)} navigation frames",
        f"dropped {s.frames_dropped} (checksum {s.bad_checksum}, length {s.bad_length}, "
        f"unknown id {s.unknown_id})",
        f"skipped {s.bytes_skipped} bytes",
    ]
    return series


def from_tlog(path: Path) -> Series:
    os.environ.setdefault("MAVLINK20", "1")
    from pymavlink import mavutil

    wanted = ["ATTITUDE", "GLOBAL_POSITION_INT", "GPS_RAW_INT", "ALTITUDE", "VFR_HUD"]
    rows: dict[str, list[tuple[float, ...]]] = {k: [] for k in wanted}
    log = mavutil.mavlink_connection(str(path), dialect="ardupilotmega")
    total = 0
    try:
        while (msg := log.recv_match(type=wanted)) is not None:
            total += 1
            t = msg._timestamp
            kind = msg.get_type()
            if kind == "ATTITUDE":
                rows[kind].append((t, msg.roll, msg.pitch, msg.yaw))
            elif kind == "GLOBAL_POSITION_INT":
                rows[kind].append((t, msg.lat, msg.lon, msg.alt, msg.vx, msg.vy, msg.vz))
            elif kind == "GPS_RAW_INT":
                rows[kind].append((t, msg.alt, msg.vel, msg.satellites_visible, msg.fix_type))
            elif kind == "ALTITUDE":
                rows[kind].append((t, msg.altitude_monotonic, msg.altitude_amsl))
            else:
                rows[kind].append((t, msg.groundspeed, msg.climb))
    finally:
        log.close()
    if not total:
        kinds = f"{', '.join(wanted[:-1])} or {wanted[-1]} messages"
        raise no_frames(str(path), path.stat().st_size, "plot", kinds)
    arrays = {k: np.array(v, dtype=np.float64).reshape(-1, _WIDTH[k]) for k, v in rows.items()}
    firsts = [a[0, 0] for a in arrays.values() if len(a)]
    start = min(firsts) if firsts else None
    series = Series("tlog", start)
    deg = 180.0 / math.pi
    if start is not None:
        a = arrays["ATTITUDE"]
        for i, key in enumerate(("roll", "pitch", "yaw"), start=1):
            series.add(key, a[:, 0] - start, a[:, i] * deg)
        g = arrays["GLOBAL_POSITION_INT"]
        series.add("speed_ins", g[:, 0] - start, np.hypot(g[:, 4], g[:, 5]) / 100)
        series.add("climb", g[:, 0] - start, -g[:, 6] / 100)
        series.add("alt_ins", g[:, 0] - start, g[:, 3] / 1000)
        placed = (g[:, 1] != 0) | (g[:, 2] != 0)
        series.add("lat", g[:, 0] - start, np.where(placed, g[:, 1] / 1e7, np.nan))
        series.add("lon", g[:, 0] - start, np.where(placed, g[:, 2] / 1e7, np.nan))
        r = arrays["GPS_RAW_INT"]
        known = r[:, 2] != 65535
        series.add("speed_gps", r[known, 0] - start, r[known, 2] / 100)
        series.add("alt_gps", r[:, 0] - start, r[:, 1] / 1000)
        series.add("satellites", r[:, 0] - start, np.where(r[:, 3] == 255, np.nan, r[:, 3]))
        series.add("fix_type", r[:, 0] - start, r[:, 4])
        b = arrays["ALTITUDE"]
        series.add("alt_baro", b[:, 0] - start, b[:, 1])
        if not len(g):  # no position messages: VFR_HUD still has the speeds
            v = arrays["VFR_HUD"]
            series.add("speed_ins", v[:, 0] - start, v[:, 1])
            series.add("climb", v[:, 0] - start, v[:, 2])
    series.notes = [
        f"{path.name}: tlog",
        f"{total} messages plotted",
        *(f"{k}: {len(v)}" for k, v in arrays.items() if len(v)),
    ]
    return series


_WIDTH = {"ATTITUDE": 4, "GLOBAL_POSITION_INT": 7, "GPS_RAW_INT": 5, "ALTITUDE": 3, "VFR_HUD": 3}
