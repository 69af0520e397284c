"""The unit's vocabulary: what the codes and bits of a 0xD1 frame mean (docs/nav-protocol.md),
and the word each surface shows for them, declared once as tables.

Where two surfaces spell the same thing differently, the row carries both: ``key`` is the value
in MQTT JSON (docs/mqtt.md), ``label`` is what people read in STATUSTEXTs, log lines, the
monitor and plots. Everything else imports them from here.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

# ---------------------------------------------------------------------------------------------
# NavFrame.state: the AHRS state in bits 0-2, health bits above it.


class AhrsState(IntEnum):
    INITIALISING = 0
    NORMAL = 1
    ERROR = 2


STATE_AHRS_MASK = 0x07
STATE_COMPASS_NEEDS_CAL = 0x08
STATE_COMPASS_FAULT = 0x10
STATE_GYRO_FAULT = 0x20
STATE_ACCEL_FAULT = 0x40
STATE_BARO_FAULT = 0x80

# The AHRS states by name (MQTT "ahrs", the status summary); bits 0-2 above 2 are undocumented.
AHRS_NAMES: dict[int, str] = {s.value: s.name.lower() for s in AhrsState}


@dataclass(frozen=True, slots=True)
class Fault:
    """One fault bit of NavFrame.state."""

    bit: int
    sensor: str  # the simulator's --fault sensor=NAME
    key: str  # MQTT: a boolean under this key
    label: str  # STATUSTEXT: "NAV: <label> fault" and "NAV: <label> fault cleared"


FAULTS: tuple[Fault, ...] = (
    Fault(STATE_COMPASS_FAULT, "compass", "compass_fault", "compass"),
    Fault(STATE_GYRO_FAULT, "gyro", "gyro_fault", "gyro"),
    Fault(STATE_ACCEL_FAULT, "accel", "accel_fault", "accelerometer"),
    Fault(STATE_BARO_FAULT, "baro", "baro_fault", "barometer"),
)

# ---------------------------------------------------------------------------------------------
# NavFrame.gps_status


class GpsStatus(IntEnum):
    """The device's gps_status; the values equal MAVLink's GPS_FIX_TYPE."""

    NO_GPS = 0
    NO_FIX = 1
    FIX_2D = 2
    FIX_3D = 3
    DGPS = 4
    RTK_FLOAT = 5
    RTK_FIXED = 6


@dataclass(frozen=True, slots=True)
class Fix:
    """One gps_status value (MAVLink's fix_type has the same values)."""

    status: GpsStatus
    key: str  # MQTT "gps_fix"
    label: str  # logs, status lines, the monitor, plots
    kind: str  # STATUSTEXT "NAV: GPS <kind> fix" when it is gained; "" for no fix


FIXES: tuple[Fix, ...] = (
    Fix(GpsStatus.NO_GPS, "no_gps", "no GPS", ""),
    Fix(GpsStatus.NO_FIX, "no_fix", "no fix", ""),
    Fix(GpsStatus.FIX_2D, "fix_2d", "2D fix", "2D"),
    Fix(GpsStatus.FIX_3D, "fix_3d", "3D fix", "3D"),
    Fix(GpsStatus.DGPS, "dgps", "DGPS fix", "DGPS"),
    Fix(GpsStatus.RTK_FLOAT, "rtk_float", "RTK float", "RTK float"),
    Fix(GpsStatus.RTK_FIXED, "rtk_fixed", "RTK fixed", "RTK fixed"),
)
FIX_BY_STATUS: dict[int, Fix] = {f.status.value: f for f in FIXES}
FIX_NAMES: dict[int, str] = {f.status.value: f.label for f in FIXES}

# ---------------------------------------------------------------------------------------------
# NavFrame.redundancy: which sensor of each kind is in use, two bits per kind.


@dataclass(frozen=True, slots=True)
class Source:
    key: str  # MQTT
    label: str  # STATUSTEXT


@dataclass(frozen=True, slots=True)
class Selection:
    """One two-bit field of the redundancy byte."""

    shift: int
    key: str  # MQTT: the source's key under this key
    label: str  # STATUSTEXT: "NAV: <label> now <source label>"
    sources: tuple[Source, ...]  # by value; other values are undocumented

    def value(self, redundancy: int) -> int:
        return (redundancy >> self.shift) & 0x03

    def source(self, redundancy: int) -> Source | None:
        value = self.value(redundancy)
        return self.sources[value] if value < len(self.sources) else None


_EXTERNAL = Source("external", "external")
_INTERNAL = Source("internal", "internal")
_IMU = (_EXTERNAL, Source("internal_1", "internal #1"), Source("internal_2", "internal #2"))
REDUNDANCY: tuple[Selection, ...] = (
    Selection(0, "accel_source", "accelerometer", _IMU),
    Selection(2, "gyro_source", "gyro", _IMU),
    Selection(4, "compass_source", "compass", (_EXTERNAL, _INTERNAL)),
    Selection(6, "gps_source", "GPS", (_INTERNAL, _EXTERNAL)),
)
