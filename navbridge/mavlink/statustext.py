"""STATUSTEXT, the one way the bridge says something to people on a ground station."""

from __future__ import annotations

from navbridge.mavlink.dialect import MAVLinkMessage, mavlink

STATUSTEXT_MAX = 50  # STATUSTEXT.text is char[50]

EMERGENCY = mavlink.MAV_SEVERITY_EMERGENCY
CRITICAL = mavlink.MAV_SEVERITY_CRITICAL
ERROR = mavlink.MAV_SEVERITY_ERROR
WARNING = mavlink.MAV_SEVERITY_WARNING
NOTICE = mavlink.MAV_SEVERITY_NOTICE
INFO = mavlink.MAV_SEVERITY_INFO
DEBUG = mavlink.MAV_SEVERITY_DEBUG


def statustext(text: str, severity: int) -> MAVLinkMessage:
    """A STATUSTEXT: ASCII (others become "?"), truncated to its 50 characters, the severity
    within MAV_SEVERITY's 0-7."""
    data = text.encode("ascii", "replace")[:STATUSTEXT_MAX]
    return mavlink.MAVLink_statustext_message(min(max(int(severity), EMERGENCY), DEBUG), data)
