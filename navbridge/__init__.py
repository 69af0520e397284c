"""navbridge: a NAV30/NAV40/NAV50 GPS/INS unit as a MAVLink 2 system."""

__version__ = "0.1.0"
