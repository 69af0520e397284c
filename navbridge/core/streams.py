"""The stream table: every message the bridge streams, one row each.

Everything about a stream that is not how its fields are filled (``messages.py``) is here: its
rate's name (the key of [mavlink.rates] and [[mavlink.endpoint_limits]]), its message id, its
default rate, its RATE_* parameter, its REQUEST_DATA_STREAM group, whether it goes with the
device's frames or from the ticks, and the bounds on its rate. The configuration's rates and
caps, the parameters, SET/GET_MESSAGE_INTERVAL, REQUEST_MESSAGE, REQUEST_DATA_STREAM and the
translator's scheduler are all made from it: adding a message is a row here and a builder.

The row order is the parameters' index order, which QGroundControl caches by index: a new row
goes at the end.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from navbridge.core import gps_input
from navbridge.core import messages as m
from navbridge.mavlink.dialect import Fields
from navbridge.mavlink.dialect import mavlink as _ml
from navbridge.nav.frames import NavFrame

EVERY_FRAME = math.inf
# Faster than any device sends frames, so the same as with every frame; also the range of the
# rate parameters (PARAM_VALUE is a float32: a rate of 1e43 Hz is none).
MAX_RATE_HZ = 1000.0
# HEARTBEAT is never off and never slower than this: routers and ground stations tell a live
# component from a dead one by it (mavlink-router, QGroundControl and MAVSDK time out after a
# few seconds without one). Every path that sets a rate keeps to it.
HEARTBEAT_MIN_HZ = 0.2


@dataclass(frozen=True, slots=True)
class Stream:
    name: str  # the rate's name: [mavlink.rates], [[mavlink.endpoint_limits]]
    msg_id: int
    param: str  # the RATE_* parameter
    default: float  # Hz; EVERY_FRAME: with every device frame; 0: off
    build: Callable[[Any, m.BuildContext], Fields | None]  # (frame, translator)
    per_frame: bool = True  # made for each device frame; else periodic, from the ticks
    group: int | None = None  # the REQUEST_DATA_STREAM group, as ArduPilot fills them
    min_hz: float = 0.0  # never slower than this, and never off unless ``may_be_off``
    may_be_off: bool = False
    # A per-frame stream goes at most with every frame: frames slower than this leave it too
    # slow for its receiver, which the translator says (core/arrivals.py, FrameFloor).
    frames_needed_hz: float = 0.0
    # Sent when this part of the frame changes (at most at the rate) and at least at
    # ``keepalive_hz`` (or the rate, if lower) even when nothing does.
    on_change: Callable[[NavFrame], object] | None = None
    keepalive_hz: float = 0.0
    needs: Callable[[NavFrame], bool] | None = None  # only for the frames that carry it
    # Only when its own section enables it ([mavlink.gps_input], which has its rate): not in
    # [mavlink.rates], and no parameter or stream control while it is off.
    optional: bool = False

    def allows(self, hz: float) -> bool:
        """Whether the stream may go at ``hz`` (0: off), by its floor."""
        return hz >= self.min_hz or (hz == 0.0 and self.may_be_off)

    @property
    def message(self) -> str:
        """The MAVLink message's name (HEARTBEAT...)."""
        return _ml.mavlink_map[self.msg_id].msgname


_S = _ml
STREAMS: tuple[Stream, ...] = (
    Stream(
        "attitude",
        _S.MAVLINK_MSG_ID_ATTITUDE,
        "RATE_ATTITUDE",
        EVERY_FRAME,
        m.attitude,
        group=_S.MAV_DATA_STREAM_EXTRA1,
    ),
    Stream(
        "global_position_int",
        _S.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
        "RATE_GLOBAL_POS",
        EVERY_FRAME,
        m.global_position_int,
        group=_S.MAV_DATA_STREAM_POSITION,
    ),
    Stream(
        "vfr_hud",
        _S.MAVLINK_MSG_ID_VFR_HUD,
        "RATE_VFR_HUD",
        EVERY_FRAME,
        m.vfr_hud,
        group=_S.MAV_DATA_STREAM_EXTRA2,
    ),
    Stream(
        "gps_raw_int",
        _S.MAVLINK_MSG_ID_GPS_RAW_INT,
        "RATE_GPS_RAW",
        5.0,
        m.gps_raw_int,
        group=_S.MAV_DATA_STREAM_EXTENDED_STATUS,
        on_change=m.gps_part,
        keepalive_hz=1.0,
    ),
    Stream(
        "altitude",
        _S.MAVLINK_MSG_ID_ALTITUDE,
        "RATE_ALTITUDE",
        5.0,
        m.altitude,
        group=_S.MAV_DATA_STREAM_EXTRA3,
    ),
    Stream(
        "attitude_quaternion",
        _S.MAVLINK_MSG_ID_ATTITUDE_QUATERNION,
        "RATE_ATT_QUAT",
        0.0,
        m.attitude_quaternion,
    ),
    # The other mounting base's attitude, only while frames carry both (134 bytes).
    Stream(
        "ahrs2",
        _S.MAVLINK_MSG_ID_AHRS2,
        "RATE_AHRS2",
        5.0,
        m.ahrs2,
        group=_S.MAV_DATA_STREAM_EXTRA1,
        needs=m.has_second_attitude,
    ),
    Stream(
        "scaled_pressure",
        _S.MAVLINK_MSG_ID_SCALED_PRESSURE,
        "RATE_PRESSURE",
        1.0,
        m.scaled_pressure,
        group=_S.MAV_DATA_STREAM_RAW_SENSORS,
    ),
    Stream(
        "heartbeat",
        _S.MAVLINK_MSG_ID_HEARTBEAT,
        "RATE_HEARTBEAT",
        1.0,
        m.heartbeat,
        per_frame=False,
        min_hz=HEARTBEAT_MIN_HZ,
    ),
    Stream(
        "sys_status",
        _S.MAVLINK_MSG_ID_SYS_STATUS,
        "RATE_SYS_STATUS",
        1.0,
        m.sys_status,
        per_frame=False,
        group=_S.MAV_DATA_STREAM_EXTENDED_STATUS,
    ),
    Stream(
        "system_time",
        _S.MAVLINK_MSG_ID_SYSTEM_TIME,
        "RATE_SYSTEM_TIME",
        1.0,
        m.system_time,
        per_frame=False,
        group=_S.MAV_DATA_STREAM_EXTRA3,
    ),
    # An autopilot's GPS: off, or at least as often as ArduPilot needs it (core/gps_input.py).
    Stream(
        "gps_input",
        _S.MAVLINK_MSG_ID_GPS_INPUT,
        "RATE_GPS_INPUT",
        gps_input.DEFAULT_RATE_HZ,
        gps_input.gps_input,
        min_hz=gps_input.MIN_RATE_HZ,
        may_be_off=True,
        frames_needed_hz=gps_input.HEALTHY_FRAME_RATE_HZ,
        optional=True,
    ),
)

BY_NAME: dict[str, Stream] = {s.name: s for s in STREAMS}
BY_ID: dict[int, Stream] = {s.msg_id: s for s in STREAMS}

# REQUEST_DATA_STREAM: each group's streams, and MAV_DATA_STREAM_ALL for every grouped one.
DATA_STREAMS: dict[int, tuple[Stream, ...]] = {}
for _stream in STREAMS:
    if _stream.group is not None:
        DATA_STREAMS[_stream.group] = (*DATA_STREAMS.get(_stream.group, ()), _stream)
DATA_STREAMS[_ml.MAV_DATA_STREAM_ALL] = tuple(s for s in STREAMS if s.group is not None)
del _stream
