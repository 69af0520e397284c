"""Stream control in process: SET/GET_MESSAGE_INTERVAL, REQUEST_DATA_STREAM and the RATE_*
parameters, as a ground station asks for them.

Messages are packed and parsed by pymavlink, as they are on the wire.
"""

from __future__ import annotations

import math

import pytest
from helpers import ack_of, command_long, nav_frame, received, vehicle_parts

from navbridge.core.params import REAL32
from navbridge.core.streams import STREAMS
from navbridge.mavlink.dialect import mavlink

NOW = 1000.0
UNIX = 1_790_000_000.0  # 2026
ATTITUDE = mavlink.MAVLINK_MSG_ID_ATTITUDE


def test_message_interval_semantics() -> None:
    t, h = vehicle_parts()
    set_, get = mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink.MAV_CMD_GET_MESSAGE_INTERVAL
    answer = h.handle(received(command_long(set_, ATTITUDE, 250_000)), NOW)
    assert ack_of(answer) == mavlink.MAV_RESULT_ACCEPTED and t.rate("attitude") == 4.0
    assert answer.messages[1].interval_us == 250_000
    h.handle(received(command_long(set_, ATTITUDE, -1)), NOW)
    assert t.rate("attitude") == 0
    assert h.handle(received(command_long(get, ATTITUDE)), NOW).messages[1].interval_us == -1
    h.handle(received(command_long(set_, ATTITUDE, 0)), NOW)
    assert math.isinf(t.rate("attitude"))  # the configured "frame"
    # Before any frame, "every frame" has no interval to tell: 0, not available.
    assert h.handle(received(command_long(get, ATTITUDE)), NOW).messages[1].interval_us == 0
    assert (
        h.handle(received(command_long(get, 27)), NOW).messages[1].interval_us == 0
    )  # RAW_IMU: never


def test_an_interval_longer_than_int32_is_answered_and_packs() -> None:
    # Found by the MAVLink input fuzzer: 13354863616 µs (3.7 h) overflowed interval_us (int32).
    # Such an interval is DENIED (MESSAGE_INTERVAL could not say it); a rate that slow can
    # still come from RATE_ATTITUDE, and its interval is then the longest int32 µs.
    _, h = vehicle_parts()
    set_, get = mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink.MAV_CMD_GET_MESSAGE_INTERVAL
    answer = h.handle(received(command_long(set_, ATTITUDE, 13_354_863_616)), NOW)
    assert ack_of(answer) == mavlink.MAV_RESULT_DENIED
    h.handle(received(mavlink.MAVLink_param_set_message(1, 1, b"RATE_ATTITUDE", 1e-4, REAL32)), NOW)
    reply = h.handle(received(command_long(get, ATTITUDE)), NOW).messages[1]
    assert reply.interval_us == 2**31 - 1
    reply.pack(mavlink.MAVLink(None, 1, 1))  # a ground station can be told
    # And a MAVLink 2 message id beyond MESSAGE_INTERVAL's uint16 field (fuzzer again).
    get = mavlink.MAV_CMD_GET_MESSAGE_INTERVAL
    answer = h.handle(received(command_long(get, 0x10000)), NOW)
    assert ack_of(answer) == mavlink.MAV_RESULT_UNSUPPORTED and len(answer.messages) == 1


def test_an_interval_between_minus_one_and_zero_is_denied_and_the_rate_kept() -> None:
    # Found by the MAVLink input fuzzer: -0.0000468 µs became a negative rate and the handler
    # failed. Only -1 (off) and 0 (default) are special; other negatives mean nothing.
    t, h = vehicle_parts()
    set_ = mavlink.MAV_CMD_SET_MESSAGE_INTERVAL
    h.handle(received(command_long(set_, ATTITUDE, 250_000)), NOW)
    for bad in (-0.5, -4.68e-5, -2.0):
        answer = h.handle(received(command_long(set_, ATTITUDE, bad)), NOW)
        assert ack_of(answer) == mavlink.MAV_RESULT_DENIED
        assert t.rate("attitude") == 4.0


def test_an_interval_shorter_than_any_frame_means_every_frame_and_its_parameter_packs() -> None:
    # Found by the MAVLink input fuzzer: 9.4e-38 µs became a rate of 1e43 Hz, which the
    # RATE_ATTITUDE parameter (float32) could not report, so PARAM_REQUEST_LIST failed.
    t, h = vehicle_parts()
    set_ = mavlink.MAV_CMD_SET_MESSAGE_INTERVAL
    for tiny in (9.4e-38, 0.5, 999.0):
        answer = h.handle(received(command_long(set_, ATTITUDE, tiny)), NOW)
        assert ack_of(answer) == mavlink.MAV_RESULT_ACCEPTED
        assert math.isinf(t.rate("attitude"))
    listed = h.handle(received(mavlink.MAVLink_param_request_list_message(1, 1)), NOW).messages
    rate = next(m for m in listed if m.param_id == "RATE_ATTITUDE")
    assert rate.param_value == -1.0  # with every frame
    packer = mavlink.MAVLink(None, 1, 1)
    for msg in listed:
        msg.pack(packer)
    h.handle(received(command_long(set_, ATTITUDE, 1001.0)), NOW)
    assert t.rate("attitude") == 1e6 / 1001.0


HEARTBEAT = mavlink.MAVLINK_MSG_ID_HEARTBEAT


@pytest.mark.parametrize(
    "interval",
    [2147483647, 3.4e38, -1, 6_000_000, 5_000_001, math.nan, math.inf, -math.inf, -0.5, 1e10],
)
def test_heartbeat_is_never_turned_off_or_slowed_below_its_floor(interval: float) -> None:
    t, h = vehicle_parts()
    set_ = mavlink.MAV_CMD_SET_MESSAGE_INTERVAL
    for msg in (
        command_long(set_, HEARTBEAT, interval),
        mavlink.MAVLink_command_int_message(
            1, 1, 0, set_, 0, 0, HEARTBEAT, interval, 0, 0, 0, 0, 0
        ),
    ):
        answer = h.handle(received(msg), NOW)
        assert ack_of(answer) == mavlink.MAV_RESULT_DENIED and len(answer.messages) == 1
        assert t.rate("heartbeat") == 1.0
    # And nothing else sets it: REQUEST_DATA_STREAM has HEARTBEAT in no group.
    h.handle(received(mavlink.MAVLink_request_data_stream_message(1, 1, 0, 0, 0)), NOW)
    assert t.rate("heartbeat") == 1.0
    with pytest.raises(ValueError):
        t.set_rate("heartbeat", 0.1)


def test_heartbeat_intervals_down_to_the_floor_and_back_to_the_default() -> None:
    t, h = vehicle_parts()
    set_ = mavlink.MAV_CMD_SET_MESSAGE_INTERVAL
    answer = h.handle(received(command_long(set_, HEARTBEAT, 5_000_000)), NOW)
    assert ack_of(answer) == mavlink.MAV_RESULT_ACCEPTED and t.rate("heartbeat") == 0.2
    assert answer.messages[1].interval_us == 5_000_000
    assert ack_of(h.handle(received(command_long(set_, HEARTBEAT, 100_000)), NOW)) == 0
    assert t.rate("heartbeat") == 10.0
    assert ack_of(h.handle(received(command_long(set_, HEARTBEAT, 0)), NOW)) == 0  # the default
    assert t.rate("heartbeat") == 1.0


@pytest.mark.parametrize(
    ("interval", "result", "hz"),
    [
        (0, mavlink.MAV_RESULT_ACCEPTED, 5.0),  # the configured rate
        (-1, mavlink.MAV_RESULT_ACCEPTED, 0.0),  # off
        # The longest int32 µs a float32 parameter carries; 2147483647 arrives as 2**31, longer
        # than MESSAGE_INTERVAL.interval_us can say.
        (2147483520, mavlink.MAV_RESULT_ACCEPTED, 1e6 / 2147483520),
        (2147483647, mavlink.MAV_RESULT_DENIED, 4.0),
        (3.4e38, mavlink.MAV_RESULT_DENIED, 4.0),
        (math.nan, mavlink.MAV_RESULT_DENIED, 4.0),
        (math.inf, mavlink.MAV_RESULT_DENIED, 4.0),
        (-math.inf, mavlink.MAV_RESULT_DENIED, 4.0),
    ],
)
def test_interval_edge_cases_for_every_other_message(interval, result, hz) -> None:
    t, h = vehicle_parts()
    set_ = mavlink.MAV_CMD_SET_MESSAGE_INTERVAL
    for name, msg_id in ((s.name, s.msg_id) for s in STREAMS):
        if name in ("heartbeat", "gps_input"):
            continue
        t.set_rate(name, 4.0)
        answer = h.handle(received(command_long(set_, msg_id, interval)), NOW)
        assert ack_of(answer) == result, name
        expected = t.configured_rate(name) if interval == 0 else hz
        assert t.rate(name) == expected, name
        for reply in answer.messages[1:]:
            reply.pack(mavlink.MAVLink(None, 1, 1))  # every answer can be sent


def test_request_message_before_and_after_the_first_frame() -> None:
    t, h = vehicle_parts()
    req = mavlink.MAV_CMD_REQUEST_MESSAGE
    result = ack_of(h.handle(received(command_long(req, ATTITUDE)), NOW))
    assert result == mavlink.MAV_RESULT_TEMPORARILY_REJECTED
    t.on_frame(nav_frame(), NOW, UNIX)
    answer = h.handle(received(command_long(req, ATTITUDE)), NOW)
    assert ack_of(answer) == mavlink.MAV_RESULT_ACCEPTED
    assert answer.messages[1].get_type() == "ATTITUDE"
    assert math.isclose(answer.messages[1].roll, nav_frame().roll, abs_tol=1e-6)
    answer = h.handle(received(command_long(req, mavlink.MAVLINK_MSG_ID_SYS_STATUS)), NOW)
    assert answer.messages[1].get_type() == "SYS_STATUS"
    # The old way QGroundControl asked for AUTOPILOT_VERSION.
    caps_cmd = mavlink.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES
    answer = h.handle(received(command_long(caps_cmd, 1)), NOW)
    assert answer.messages[1].get_type() == "AUTOPILOT_VERSION"


@pytest.mark.parametrize(
    "ask",
    [
        command_long(
            mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_HOME_POSITION
        ),  # MAVSDK
        command_long(mavlink.MAV_CMD_GET_HOME_POSITION),
    ],
)
def test_home_position_on_request_once_home_is_known(ask) -> None:
    t, h = vehicle_parts()
    assert ack_of(h.handle(received(ask), NOW)) == mavlink.MAV_RESULT_TEMPORARILY_REJECTED
    t.on_frame(nav_frame(gps_status=2), NOW, UNIX)  # a 2D fix is no home
    answer = h.handle(received(ask), NOW)
    assert ack_of(answer) == mavlink.MAV_RESULT_TEMPORARILY_REJECTED
    assert len(answer.messages) == 1
    frame = nav_frame(gps_status=3)
    t.on_frame(frame, NOW + 1, UNIX)
    answer = h.handle(received(ask), NOW + 2)
    assert ack_of(answer) == mavlink.MAV_RESULT_ACCEPTED
    home = answer.messages[1]
    assert home.get_type() == "HOME_POSITION"
    assert (home.latitude, home.longitude) == (round(frame.lat * 1e7), round(frame.lon * 1e7))
    assert home.altitude == round(frame.alt * 1000)


def test_request_data_stream_sets_a_group_and_stops_it() -> None:
    t, h = vehicle_parts()
    extended_status = mavlink.MAV_DATA_STREAM_EXTENDED_STATUS
    h.handle(
        received(mavlink.MAVLink_request_data_stream_message(1, 1, extended_status, 3, 1)), NOW
    )
    assert t.rate("sys_status") == 3 and t.rate("gps_raw_int") == 3
    assert math.isinf(t.rate("attitude"))  # another group: unchanged
    h.handle(received(mavlink.MAVLink_request_data_stream_message(1, 1, 0, 0, 0)), NOW)  # ALL, stop
    assert t.rate("attitude") == 0 and t.rate("heartbeat") == 1.0  # HEARTBEAT is in no group


def test_timesync_is_answered_and_answers_are_not() -> None:
    _, h = vehicle_parts()
    (reply,) = h.handle(received(mavlink.MAVLink_timesync_message(0, 42)), NOW).messages
    assert reply.tc1 == round(NOW * 1e9) and reply.ts1 == 42
    assert h.handle(received(mavlink.MAVLink_timesync_message(5, 42)), NOW) is None
