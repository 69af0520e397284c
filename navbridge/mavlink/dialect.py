"""The one place that chooses the MAVLink dialect.

ardupilotmega is a superset of common and carries MAG_CAL_PROGRESS, which common does not;
importing the v20 module directly makes every message MAVLink 2 without MAVLINK20 in the
environment.
"""

from pymavlink.dialects.v20 import ardupilotmega as mavlink

MAVLinkMessage = mavlink.MAVLink_message

__all__ = ["MAVLinkMessage", "mavlink"]
