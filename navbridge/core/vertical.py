"""The vertical-base swap: a 134-byte frame seen from its second ("vertical mode") attitude.
docs/mavlink-mapping.md, "Two mounting bases", says what is reported in which base."""

from __future__ import annotations

from dataclasses import fields
from operator import attrgetter

from navbridge.mavlink.units import rates_in_base
from navbridge.nav.frames import NavFrame

# device.attitude_base: which mounting base ATTITUDE and all made from roll/pitch/yaw report.
ATTITUDE_BASE_PRIMARY = "primary"
ATTITUDE_BASE_VERTICAL = "vertical"
ATTITUDE_BASES = (ATTITUDE_BASE_PRIMARY, ATTITUDE_BASE_VERTICAL)
TEXT_NO_VERTICAL = "NAV: no vertical attitude; ATTITUDE is primary"
TEXT_VERTICAL = "NAV: ATTITUDE is the vertical base"

# A frame's values in field order, and where the attitude goes among them: a frame seen from the
# vertical base is built from them at half the cost of dataclasses.replace.
_FRAME_FIELDS = tuple(f.name for f in fields(NavFrame))
_frame_values = attrgetter(*_FRAME_FIELDS)
_ATTITUDE_SLOTS = tuple(
    _FRAME_FIELDS.index(name)
    for name in (
        "roll",
        "pitch",
        "yaw",
        "roll_rate",
        "pitch_rate",
        "yaw_rate",
        "roll2",
        "pitch2",
        "yaw2",
    )
)


class VerticalBase:
    """The frames seen from the vertical base, while that is the base asked for."""

    __slots__ = ("missing",)

    def __init__(self) -> None:
        # Whether the latest frame lacked the vertical attitude (None: no frame since the base
        # was chosen).
        self.missing: bool | None = None

    @property
    def in_use(self) -> str:
        """The base reported for the latest frame: the primary while the frames carry no
        vertical attitude."""
        return ATTITUDE_BASE_PRIMARY if self.missing else ATTITUDE_BASE_VERTICAL

    def see(self, frame: NavFrame) -> NavFrame:
        """``frame`` as seen from the vertical base: its two attitudes change places and the
        body rates are turned onto the vertical base's axes, so that every message made from
        roll/pitch/yaw reports the vertical base. A frame without one (116 or 122 bytes) is
        left as it is: the primary base (core/device_watch.py announces the change)."""
        roll2 = frame.roll2
        pitch2 = frame.pitch2
        yaw2 = frame.yaw2
        if roll2 is None or pitch2 is None or yaw2 is None:
            self.missing = True
            return frame
        self.missing = False
        primary = (frame.roll, frame.pitch, frame.yaw)
        p, q, r = rates_in_base(
            primary, (roll2, pitch2, yaw2), (frame.roll_rate, frame.pitch_rate, frame.yaw_rate)
        )
        values = list(_frame_values(frame))
        seen = (roll2, pitch2, yaw2, p, q, r, *primary)
        for slot, value in zip(_ATTITUDE_SLOTS, seen, strict=True):
            values[slot] = value
        return NavFrame(*values)
