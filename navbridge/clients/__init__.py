"""Ground-station clients of a running daemon over MAVLink: the link (link.py), the monitor and
the compass-calibration client. See docs/tools.md."""
