"""The frames the NAV unit exchanges, declared once (see ``layout.py``).

``python -m navbridge.nav.frames`` prints their field tables, for the docs.

The field order is the wire order. Field names are the vendor's, so JSON keys and CSV columns
match the manual. Values are in the declared unit: angles in radians (the vendor's degree and
0.1-degree fields are converted), latitude/longitude in degrees, lengths in metres.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntEnum

from navbridge.nav.layout import Layout, spec
from navbridge.nav.names import STATE_AHRS_MASK

NAV_FRAME_ID = 0xD1
MAGCAL_STATUS_ID = 0xA1
MAGCAL_COMMAND_ID = 0xCC

# The three legitimate 0xD1 lengths: before March 2019, the default since, and with the
# optional second ("vertical mode") attitude.
NAV_LENGTH_LEGACY = 116
NAV_LENGTH_DEFAULT = 122
NAV_LENGTH_FULL = 134
NAV_LENGTHS = (NAV_LENGTH_LEGACY, NAV_LENGTH_DEFAULT, NAV_LENGTH_FULL)
MAGCAL_STATUS_LENGTH = 87
MAGCAL_COMMAND_LENGTH = 7

DEG = math.pi / 180.0
DECIDEG = math.pi / 1800.0


# Frames are values that nothing changes, yet not frozen: a frozen dataclass's __init__ stores
# each field through object.__setattr__, which made decoding a frame several times slower.
@dataclass(slots=True)
class NavFrame:
    """A decoded 0xD1 navigation frame."""

    counter: int = spec("U32", doc="frame counter")
    state: int = spec(
        "U8",
        doc="bits 0-2 AHRS state (0 init, 1 normal, 2 error); bit 3 compass needs calibration; "
        "bits 4-7 compass, gyro, accelerometer, barometer fault",
    )
    pitch: float = spec("F32", "rad", doc="nose up positive")
    roll: float = spec("F32", "rad", doc="right wing down positive")
    yaw: float = spec("F32", "rad", doc="north 0, east +pi/2, west -pi/2")
    yaw_gps: float = spec("F32", "rad", DEG, "GPS course over ground (degrees on the wire)")
    pitch_rate: float = spec("F32", "rad/s", doc="nose up positive")
    roll_rate: float = spec("F32", "rad/s", doc="right roll positive")
    yaw_rate: float = spec("F32", "rad/s", doc="clockwise positive")
    lon: float = spec("S32", "deg", 1e-7, "INS longitude (before latitude on the wire)")
    lat: float = spec("S32", "deg", 1e-7, "INS latitude")
    alt_baro: float = spec("S32", "m", 0.01, "raw barometric altitude")
    alt_gps: float = spec("S32", "m", 0.01, "raw GPS altitude")
    alt: float = spec("S32", "m", 0.01, "INS/EKF altitude; 0 at start without GPS")
    velocity_n: float = spec("F32", "m/s", doc="INS velocity north")
    velocity_e: float = spec("F32", "m/s", doc="INS velocity east")
    velocity_d: float = spec("F32", "m/s", doc="INS velocity down")
    velocity_air: float = spec("F32", "m/s", doc="airspeed; not measured, marked invalid")
    accel_n: float = spec("F32", "m/s^2", doc="acceleration north (AHRS)")
    accel_e: float = spec("F32", "m/s^2", doc="acceleration east")
    accel_d: float = spec("F32", "m/s^2", doc="acceleration down")
    satellite_num: int = spec("U8", doc="satellites used")
    hdop: float = spec("U16", "", 0.01, "horizontal dilution of precision")
    vdop: float = spec("U16", "", 0.01, "vertical dilution of precision")
    gps_status: int = spec("U8", doc="0 no GPS, 1 no fix, 2 2D, 3 3D, 4 DGPS, 5 RTK float, 6 RTK")
    gps_hh: int = spec("U8", "h", doc="GPS time of day, hours")
    gps_mm: int = spec("U8", "min", doc="minutes")
    gps_ss: int = spec("U8", "s", doc="seconds")
    temperature: int = spec("S8", "degC", doc="temperature")
    HDT: float = spec("S16", "rad", DECIDEG, "dual-antenna heading (0.1 deg on the wire)")
    HDG_Dev: float = spec("S16", "rad", DECIDEG, "dual-antenna heading standard deviation")
    redundancy: int = spec(
        "U8",
        doc="sensor in use: bits 0-1 accel, 2-3 gyro (0 external, 1 internal #1, 2 internal #2), "
        "4-5 compass (0 external, 1 internal), 6-7 GPS (0 internal, 1 external)",
    )
    GPS0_DT: float = spec("U8", "s", 0.1, "internal GPS sample interval")
    GPS1_DT: float = spec("U8", "s", 0.1, "external GPS sample interval")
    GPS_vn: float = spec("F32", "m/s", doc="GPS velocity north")
    GPS_ve: float = spec("F32", "m/s", doc="GPS velocity east")
    GPS_vd: float = spec("F32", "m/s", doc="GPS velocity down")
    gps_ms: int | None = spec("U16", "ms", doc="milliseconds within the second", since=122)
    gps_day: int | None = spec("U8", "d", doc="day of the GPS week, 0-6", since=122)
    gps_week: int | None = spec("U16", "wk", doc="GPS week modulo 1024", since=122)
    ahrs_state: int | None = spec("U8", doc="vendor test value", since=122)
    pitch2: float | None = spec("F32", "rad", doc="second mounting base attitude", since=134)
    roll2: float | None = spec("F32", "rad", doc="second mounting base attitude", since=134)
    yaw2: float | None = spec("F32", "rad", doc="second mounting base attitude", since=134)

    @property
    def ahrs(self) -> int:
        return self.state & STATE_AHRS_MASK


@dataclass(slots=True)  # not frozen, as NavFrame
class CompassCalState:
    """One mag_cali_state_t: field for field MAVLink's MAG_CAL_PROGRESS."""

    direction_x: float = spec("F32", doc="body-frame direction vector, for display")
    direction_y: float = spec("F32")
    direction_z: float = spec("F32")
    compass_id: int = spec("U8", doc="compass being calibrated")
    cal_mask: int = spec("U8", doc="bitmask of compasses being calibrated")
    cal_status: int = spec(
        "U8", doc="0 not started, 1 waiting, 2 step 1, 3 step 2, 4 success, 5 failed"
    )
    attempt: int = spec("U8", doc="attempt number")
    completion_pct: int = spec("U8", "%", doc="percent complete")
    completion_mask: bytes = spec("U8[10]", doc="bitmask of sphere sections covered")


@dataclass(frozen=True, slots=True)
class MagCalStatus:
    """A decoded 0xA1 frame: the calibration state of compasses 1, 2 and 3."""

    compasses: tuple[CompassCalState, CompassCalState, CompassCalState]


class MagCalAction(IntEnum):
    """The action byte of a 0xCC command frame."""

    START = 0x01
    CANCEL = 0x02
    ACCEPT = 0x03
    QUERY = 0x04


@dataclass(frozen=True, slots=True)
class MagCalCommand:
    """A decoded 0xCC frame (what the device receives)."""

    action: int


NAV_LAYOUT = Layout(NavFrame)
COMPASS_LAYOUT = Layout(CompassCalState)

# The payload ends where the manual says each firmware generation ends it.
assert NAV_LAYOUT.payload_size(NAV_LENGTH_LEGACY) == NAV_LENGTH_LEGACY - 6
assert NAV_LAYOUT.payload_size(NAV_LENGTH_DEFAULT) == NAV_LENGTH_DEFAULT - 6
assert NAV_LAYOUT.payload_size(NAV_LENGTH_FULL) == NAV_LENGTH_FULL - 6
assert COMPASS_LAYOUT.size * 3 == MAGCAL_STATUS_LENGTH - 6

Frame = NavFrame | MagCalStatus | MagCalCommand


def main() -> None:
    print("## 0xD1 navigation frame payload\n")
    print(NAV_LAYOUT.doc_table())
    print("\n## 0xA1 compass calibration status: three of these structs\n")
    print(COMPASS_LAYOUT.doc_table())


if __name__ == "__main__":
    main()
