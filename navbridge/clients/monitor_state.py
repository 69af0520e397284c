"""What ``navbridge monitor`` knows of a daemon, from the MAVLink it hears. No I/O, no clock.

:meth:`MonitorState.on_message` takes each message from the daemon with the time it arrived;
the view reads the latest values, the rate of each message type over the last ``RATE_WINDOW``
seconds, the recent STATUSTEXTs and the compass calibration, all relative to a ``now`` it passes.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field
from typing import Any

from navbridge.mavlink.dialect import mavlink
from navbridge.nav.names import FIX_NAMES

RATE_WINDOW = 5.0  # s over which message rates are counted
TEXTS_KEPT = 6
STALE_AFTER = 3.0  # s without a message before the daemon is shown as gone quiet

# SYS_STATUS sensor bits the daemon reports (mavlink-mapping.md), in display order.
SENSORS = {
    "gyro": mavlink.MAV_SYS_STATUS_SENSOR_3D_GYRO,
    "accel": mavlink.MAV_SYS_STATUS_SENSOR_3D_ACCEL,
    "mag": mavlink.MAV_SYS_STATUS_SENSOR_3D_MAG,
    "baro": mavlink.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE,
    "GPS": mavlink.MAV_SYS_STATUS_SENSOR_GPS,
    "AHRS": mavlink.MAV_SYS_STATUS_AHRS,
}


def enum_name(enum: str, value: int, prefix: str) -> str:
    entry = mavlink.enums.get(enum, {}).get(value)
    if entry is None:
        return str(value)
    return entry.name.removeprefix(prefix).lower().replace("_", " ")


@dataclass(slots=True)
class Compass:
    status: int = 0
    pct: int = 0
    attempt: int = 0
    report: Any = None  # the MAG_CAL_REPORT, once one came


@dataclass(slots=True)
class MonitorState:
    latest: dict[str, Any] = field(default_factory=dict)
    counts: dict[str, int] = field(default_factory=dict)
    texts: deque[tuple[float, int, str]] = field(default_factory=lambda: deque(maxlen=TEXTS_KEPT))
    compasses: dict[int, Compass] = field(default_factory=dict)
    first_heard: float | None = None
    last_heard: float | None = None
    _arrivals: dict[str, deque[float]] = field(default_factory=dict)

    def on_message(self, msg: Any, now: float) -> None:
        kind = msg.get_type()
        if kind == "BAD_DATA":
            return
        if self.first_heard is None:
            self.first_heard = now
        self.last_heard = now
        self.latest[kind] = msg
        self.counts[kind] = self.counts.get(kind, 0) + 1
        self._arrivals.setdefault(kind, deque()).append(now)
        if kind == "STATUSTEXT":
            self.texts.append((now, msg.severity, msg.text))
        elif kind == "MAG_CAL_PROGRESS":
            c = self.compasses.setdefault(msg.compass_id, Compass())
            c.status, c.pct, c.attempt = msg.cal_status, msg.completion_pct, msg.attempt
        elif kind == "MAG_CAL_REPORT":
            c = self.compasses.setdefault(msg.compass_id, Compass())
            c.status, c.report = msg.cal_status, msg
            if msg.cal_status == mavlink.MAG_CAL_SUCCESS:
                c.pct = 100

    def rates(self, now: float) -> dict[str, float]:
        """Messages per second of each type over the last RATE_WINDOW (or since first heard)."""
        out = {}
        start = now - RATE_WINDOW
        span = min(RATE_WINDOW, now - self.first_heard) if self.first_heard is not None else 0
        for kind, arrivals in sorted(self._arrivals.items()):
            while arrivals and arrivals[0] < start:
                arrivals.popleft()
            out[kind] = len(arrivals) / span if span > 0 else 0.0
        return out

    def silent_for(self, now: float) -> float | None:
        return None if self.last_heard is None else now - self.last_heard

    # -- what the view shows, as plain values ---------------------------------------------------

    def attitude(self) -> dict[str, float] | None:
        att = self.latest.get("ATTITUDE")
        if att is None:
            return None
        deg = 180.0 / math.pi
        return {
            "roll": att.roll * deg,
            "pitch": att.pitch * deg,
            "yaw": att.yaw * deg,
            "rollspeed": att.rollspeed * deg,
            "pitchspeed": att.pitchspeed * deg,
            "yawspeed": att.yawspeed * deg,
        }

    def position(self) -> dict[str, float] | None:
        gpi = self.latest.get("GLOBAL_POSITION_INT")
        if gpi is None:
            return None
        placed = gpi.lat != 0 or gpi.lon != 0
        return {
            "lat": gpi.lat / 1e7 if placed else math.nan,
            "lon": gpi.lon / 1e7 if placed else math.nan,
            "alt": gpi.alt / 1000,
            "relative_alt": gpi.relative_alt / 1000,
            "ground_speed": math.hypot(gpi.vx, gpi.vy) / 100,
            "climb": -gpi.vz / 100,
            "heading": gpi.hdg / 100 if gpi.hdg != 65535 else math.nan,
        }

    def gps(self) -> dict[str, Any] | None:
        raw = self.latest.get("GPS_RAW_INT")
        if raw is None:
            return None
        return {
            "fix": FIX_NAMES.get(raw.fix_type, f"fix type {raw.fix_type}"),
            "fix_type": raw.fix_type,
            "satellites": raw.satellites_visible if raw.satellites_visible != 255 else None,
            "hdop": raw.eph / 100 if raw.eph != 65535 else None,
            "vdop": raw.epv / 100 if raw.epv != 65535 else None,
        }

    def health(self) -> dict[str, Any] | None:
        hb, st = self.latest.get("HEARTBEAT"), self.latest.get("SYS_STATUS")
        if hb is None and st is None:
            return None
        out: dict[str, Any] = {}
        if hb is not None:
            out["state"] = enum_name("MAV_STATE", hb.system_status, "MAV_STATE_")
        if st is not None:
            out["sensors"] = {
                name: (
                    bool(st.onboard_control_sensors_present & bit),
                    bool(st.onboard_control_sensors_health & bit),
                )
                for name, bit in SENSORS.items()
            }
            out["errors_comm"] = st.errors_comm
            out["drop_rate_pct"] = st.drop_rate_comm / 100
            out["bad_checksum"] = st.errors_count1
            out["bad_length"] = st.errors_count2
            out["unknown_id"] = st.errors_count3
            out["odd_length"] = st.errors_count4
        return out
