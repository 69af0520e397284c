"""nav/names.py: each table covers what the manual documents, once."""

from __future__ import annotations

from navbridge.nav.names import (
    AHRS_NAMES,
    FAULTS,
    FIXES,
    REDUNDANCY,
    STATE_AHRS_MASK,
    STATE_COMPASS_NEEDS_CAL,
    AhrsState,
    GpsStatus,
)


def test_every_gps_status_has_one_row() -> None:
    assert [f.status for f in FIXES] == list(GpsStatus)
    assert len({f.key for f in FIXES}) == len({f.label for f in FIXES}) == len(FIXES)
    assert [f.kind for f in FIXES if f.status >= GpsStatus.FIX_2D] == [
        "2D",
        "3D",
        "DGPS",
        "RTK float",
        "RTK fixed",
    ]


def test_the_state_bits_are_each_declared_once() -> None:
    bits = [STATE_AHRS_MASK, STATE_COMPASS_NEEDS_CAL, *(f.bit for f in FAULTS)]
    assert sum(bits) == 0xFF and len(set(bits)) == len(bits)
    assert list(AHRS_NAMES) == list(AhrsState)


def test_the_redundancy_fields_cover_the_byte() -> None:
    assert [s.shift for s in REDUNDANCY] == [0, 2, 4, 6]
    gyro = next(s for s in REDUNDANCY if s.key == "gyro_source")
    assert gyro.source(0b1000) is not None and gyro.source(0b1000).key == "internal_2"
    assert gyro.source(0b1100) is None  # 3: undocumented
