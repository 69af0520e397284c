"""What the calibration machine (magcal.py) says: MAG_CAL_PROGRESS, MAG_CAL_REPORT and the
device's latest 0xA1 for status displays. docs/mavlink-mapping.md, "Compass calibration"."""

from __future__ import annotations

import math

from navbridge.mavlink.dialect import MAVLinkMessage, mavlink
from navbridge.nav.frames import CompassCalState, MagCalStatus

_NAN = math.nan


def progress(compass_id: int, mask: int, s: CompassCalState) -> MAVLinkMessage:
    """MAG_CAL_PROGRESS: the device's values, but the calibration's mask."""
    return mavlink.MAVLink_mag_cal_progress_message(
        compass_id=compass_id,
        cal_mask=mask,
        cal_status=s.cal_status,
        attempt=s.attempt,
        completion_pct=s.completion_pct,
        completion_mask=list(s.completion_mask),
        direction_x=s.direction_x,
        direction_y=s.direction_y,
        direction_z=s.direction_z,
    )


def report(compass_id: int, mask: int, cal_status: int, autosaved: int) -> MAVLinkMessage:
    """MAG_CAL_REPORT of a compass's result."""
    # The device computes offsets and a fit but does not tell: NaN is "not known", where 0
    # would read as a perfect fit and zero offsets.
    return mavlink.MAVLink_mag_cal_report_message(
        compass_id=compass_id,
        cal_mask=mask,
        cal_status=cal_status,
        autosaved=autosaved,
        fitness=_NAN,
        ofs_x=_NAN,
        ofs_y=_NAN,
        ofs_z=_NAN,
        diag_x=_NAN,
        diag_y=_NAN,
        diag_z=_NAN,
        offdiag_x=_NAN,
        offdiag_y=_NAN,
        offdiag_z=_NAN,
        orientation_confidence=_NAN,
        old_orientation=0,
        new_orientation=0,
        scale_factor=_NAN,
    )


def status_name(status: int) -> str | None:
    """A MAG_CAL_STATUS by name ("running_step_one"), None for a value MAVLink does not name."""
    entry = mavlink.enums["MAG_CAL_STATUS"].get(status)
    return entry.name.removeprefix("MAG_CAL_").lower() if entry else None


def device_summary(status: MagCalStatus | None) -> list[dict[str, int]] | None:
    """The device's latest 0xA1, compass by compass, as plain JSON values."""
    if status is None:
        return None
    return [
        {
            "compass_id": s.compass_id,
            "cal_mask": s.cal_mask,
            "cal_status": s.cal_status,
            "attempt": s.attempt,
            "pct": s.completion_pct,
        }
        for s in status.compasses
    ]
