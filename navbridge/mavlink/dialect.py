"""The one place that chooses the MAVLink dialect.

ardupilotmega is a superset of common and carries MAG_CAL_PROGRESS, which common does not;
importing the v20 module directly makes every message MAVLink 2 without MAVLINK20 in the
environment.
"""

from __future__ import annotations

from pymavlink.dialects.v20 import ardupilotmega as mavlink

MAVLinkMessage = mavlink.MAVLink_message

# STATUSTEXT severities as people read them: 4 -> "WARNING".
SEVERITY_NAMES: dict[int, str] = {
    value: entry.name.removeprefix("MAV_SEVERITY_")
    for value, entry in mavlink.enums["MAV_SEVERITY"].items()
    if entry.name.startswith("MAV_SEVERITY_") and not entry.name.endswith("_ENUM_END")
}

__all__ = ["SEVERITY_NAMES", "MAVLinkMessage", "mavlink"]
